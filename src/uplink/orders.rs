//! The orders from the command post, as a walker keeps them: the latest of each kind
//! that is for this walker, from the post's own order topics only. Anything else on
//! those topics (another team's, a kind on another kind's topic, garbage) is refused and
//! counted, as the post does for walkers. Under the ACL of `docs/mosquitto/acl` only the
//! post's login may publish there; without it anyone on the broker could, unless the
//! team has an order key (`team.order_key` at the post, `uplink.order_key` on the
//! walkers): then only orders the post signed with it are believed.

use super::TOPIC_ROOT;
use super::message::{ORDERS, OrderMessage, POST_LEVEL};

/// What a walker holds of the post's orders.
#[derive(Debug, Clone, Default, PartialEq, serde::Serialize)]
pub struct OrderBook {
    /// The latest order of each kind for this walker (an order for others is not kept).
    pub orders: Vec<OrderMessage>,
    /// Messages on the order topics not believed.
    pub refused: u64,
    pub last_refusal: Option<String>,
}

/// The topic filter a walker subscribes to.
pub fn order_filter(team: &str) -> String {
    format!("{TOPIC_ROOT}/{team}/{POST_LEVEL}/order/+")
}

impl OrderBook {
    /// A message on the order topics: true when the walker's orders changed.
    pub fn on_publish(
        &mut self,
        team: &str,
        walker: &str,
        key: &str,
        topic: &str,
        payload: &[u8],
    ) -> bool {
        match OrderMessage::receive_signed(team, topic, payload, key) {
            Ok(o) => {
                let before = self.orders.clone();
                // An order for others leaves this walker's own of its kind (a way sent
                // to another rescuer is not this one's way taken away).
                if o.is_for(walker) {
                    self.orders.retain(|x| x.order != o.order);
                    self.orders.push(o);
                }
                self.orders
                    .sort_by_key(|x| ORDERS.iter().position(|k| *k == x.order));
                before != self.orders
            }
            Err(r) => {
                self.refused += 1;
                self.last_refusal = Some(r.to_string());
                false
            }
        }
    }

    /// The latest roll call for this walker, if any.
    pub fn roll_call(&self) -> Option<&OrderMessage> {
        self.orders.iter().find(|o| o.order == "roll-call")
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::uplink::message::order_topic;

    fn order(kind: &str, to: &[&str]) -> Vec<u8> {
        serde_json::to_vec(&OrderMessage {
            team: "t".into(),
            id: format!("p1-{kind}"),
            order: kind.into(),
            to: to.iter().map(|s| s.to_string()).collect(),
            t_utc: "2026-12-16T12:00:00.000Z".into(),
            note: String::new(),
            way: None,
            mac: None,
        })
        .unwrap()
    }

    #[test]
    fn a_walker_keeps_its_own_orders_from_the_post_topics_only() {
        let mut b = OrderBook::default();
        assert!(b.on_publish(
            "t",
            "w1",
            "",
            &order_topic("t", "evacuate"),
            &order("evacuate", &[])
        ));
        assert!(b.on_publish(
            "t",
            "w1",
            "",
            &order_topic("t", "roll-call"),
            &order("roll-call", &["w1", "w2"])
        ));
        // For another walker: not kept.
        assert!(!b.on_publish(
            "t",
            "w1",
            "",
            &order_topic("t", "ack-mayday"),
            &order("ack-mayday", &["w3"])
        ));
        assert_eq!(b.orders.len(), 2);
        assert_eq!(b.roll_call().unwrap().id, "p1-roll-call");
        // On another kind's topic, another team's, garbage: refused and counted.
        for (topic, payload) in [
            (order_topic("t", "roll-call"), order("evacuate", &[])),
            (order_topic("u", "evacuate"), order("evacuate", &[])),
            (order_topic("t", "evacuate"), br#"{"order":1}"#.to_vec()),
        ] {
            assert!(!b.on_publish("t", "w1", "", &topic, &payload));
        }
        assert_eq!(b.refused, 3);
        assert_eq!(b.orders.len(), 2);
        // With the team's order key: only what the post signed.
        let key = "correct horse battery staple";
        let mut signed: OrderMessage = serde_json::from_slice(&order("evacuate", &[])).unwrap();
        signed.id = "p2-1".into();
        signed.sign(key);
        let json = serde_json::to_vec(&signed).unwrap();
        let topic = order_topic("t", "evacuate");
        let mut b = OrderBook::default();
        assert!(!b.on_publish("t", "w1", key, &topic, &order("evacuate", &[])));
        assert!(!b.on_publish("t", "w1", "another key, as long", &topic, &json));
        let mut tampered = signed.clone();
        tampered.to = vec!["w9".into()];
        let tampered = serde_json::to_vec(&tampered).unwrap();
        assert!(!b.on_publish("t", "w1", key, &topic, &tampered));
        assert_eq!(b.refused, 3);
        assert!(b.on_publish("t", "w1", key, &topic, &json));
    }

    #[test]
    fn a_way_sent_to_another_rescuer_leaves_this_walkers_own() {
        let way = |to: &str, id: &str| {
            let mut o: OrderMessage = serde_json::from_slice(&order("way", &[to])).unwrap();
            o.id = id.into();
            o.way = Some(crate::uplink::rescue::WayPlan {
                walker: "w9".into(),
                points: vec![[0.0; 4]],
                geo: Vec::new(),
                ce95_m: 1.0,
            });
            serde_json::to_vec(&o).unwrap()
        };
        let topic = order_topic("t", "way");
        let mut b = OrderBook::default();
        assert!(b.on_publish("t", "w1", "", &topic, &way("w1", "p-1")));
        assert!(!b.on_publish("t", "w1", "", &topic, &way("w2", "p-2")));
        assert_eq!(b.orders.len(), 1);
        assert_eq!(b.orders[0].id, "p-1");
        assert!(b.on_publish("t", "w1", "", &topic, &way("w1", "p-3")));
        assert_eq!(b.orders[0].id, "p-3");
        assert_eq!(b.refused, 0);
        // A way order for the walker it leads to, for no one, without its way; a way
        // on another order: refused.
        let mut bad: Vec<(String, Vec<u8>)> = Vec::new();
        for to in [&["w9"][..], &[]] {
            let mut o: OrderMessage = serde_json::from_slice(&way("w1", "p-4")).unwrap();
            o.to = to.iter().map(|s| s.to_string()).collect();
            bad.push((topic.clone(), serde_json::to_vec(&o).unwrap()));
        }
        let mut o: OrderMessage = serde_json::from_slice(&way("w1", "p-5")).unwrap();
        o.way = None;
        bad.push((topic.clone(), serde_json::to_vec(&o).unwrap()));
        let mut o: OrderMessage = serde_json::from_slice(&way("w1", "p-6")).unwrap();
        o.order = "evacuate".into();
        bad.push((
            order_topic("t", "evacuate"),
            serde_json::to_vec(&o).unwrap(),
        ));
        for (topic, payload) in &bad {
            assert!(!b.on_publish("t", "w1", "", topic, payload));
        }
        assert_eq!(b.refused, 4);
    }
}
