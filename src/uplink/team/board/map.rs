//! The post's map of the team: each walker's track in its own anchor's frame, put on
//! one map whose reference and fit no single walker sets.

use std::collections::BTreeSet;

use super::{TeamBoard, WalkerBoard};
use crate::uplink::StateMessage;
use crate::walk::geo::Origin;

/// The least radius around the team a fitted map shows whole, m.
const FIT_MIN_RADIUS_M: f64 = 100.0;
/// Walkers heard within this of the latest set the fitted map's centre, s.
const FIT_FRESH_S: f64 = 30.0;

impl TeamBoard {
    /// The geodetic reference of the shared map: the median of the walkers' anchors,
    /// latitude and longitude apart, so no single walker (a ghost at the pole) sets it.
    pub fn reference(&self) -> Option<Origin> {
        let mut lats: Vec<f64> = Vec::new();
        let mut lons: Vec<f64> = Vec::new();
        for (la, lo) in self.walkers.values().filter_map(|w| w.anchor) {
            lats.push(la);
            lons.push(lo);
        }
        let median = |v: &mut Vec<f64>| {
            v.sort_by(f64::total_cmp);
            v.get((v.len().max(1) - 1) / 2).copied()
        };
        Some(Origin {
            lat_deg: median(&mut lats)?,
            lon_deg: median(&mut lons)?,
            alt_m: 0.0,
            heading_deg: 90.0,
        })
    }

    /// Where a walker's track point lies on the shared map (m east/north of
    /// [`TeamBoard::reference`]; local tracks as they are: walkers that start from the
    /// same marked point, facing the same way, share that frame).
    fn shared_offset(w: &WalkerBoard, reference: Option<&Origin>) -> (f64, f64) {
        match (w.anchor, reference) {
            (Some(a), Some(r)) => crate::walk::geo::east_north_m((r.lat_deg, r.lon_deg), a),
            _ => (0.0, 0.0),
        }
    }

    /// A walker's track on the shared map.
    pub fn shared_track(&self, w: &WalkerBoard) -> Vec<(f64, f64)> {
        let r = self.reference();
        let (dx, dy) = Self::shared_offset(w, r.as_ref());
        w.track.iter().map(|(x, y)| (x + dx, y + dy)).collect()
    }

    /// A walker's last position on the shared map.
    pub fn shared_position(
        &self,
        w: &WalkerBoard,
        reference: Option<&Origin>,
    ) -> Option<(f64, f64)> {
        let (dx, dy) = Self::shared_offset(w, reference);
        w.track.last().map(|(x, y)| (x + dx, y + dy))
    }

    /// The walkers a fitted map shows whole: those near the team, within ten times the
    /// median distance of the walkers from their median position (and at least
    /// [`FIT_MIN_RADIUS_M`]). One far outlier (a ghost at the pole, an origin typed
    /// wrong) does not shrink everyone else to a dot; it is drawn at the map's edge.
    /// The centre is set by the walkers heard from lately (within
    /// [`FIT_FRESH_S`] of the latest), when there are any.
    pub fn fit_walkers(&self) -> BTreeSet<String> {
        let r = self.reference();
        let at: Vec<(&str, f64, (f64, f64))> = self
            .walkers
            .values()
            .filter_map(|w| {
                Some((
                    w.name.as_str(),
                    w.last_rx_s,
                    self.shared_position(w, r.as_ref())?,
                ))
            })
            .collect();
        let latest = at.iter().map(|a| a.1).fold(f64::NEG_INFINITY, f64::max);
        let fresh: Vec<(f64, f64)> = at
            .iter()
            .filter(|a| a.1 >= latest - FIT_FRESH_S)
            .map(|a| a.2)
            .collect();
        let median = |mut v: Vec<f64>| {
            v.sort_by(f64::total_cmp);
            v.get((v.len().max(1) - 1) / 2).copied().unwrap_or(0.0)
        };
        let c = (
            median(fresh.iter().map(|p| p.0).collect()),
            median(fresh.iter().map(|p| p.1).collect()),
        );
        let d = |p: (f64, f64)| (p.0 - c.0).hypot(p.1 - c.1);
        let scale = median(fresh.iter().map(|p| d(*p)).collect());
        let radius = (10.0 * scale).max(FIT_MIN_RADIUS_M);
        at.iter()
            .filter(|a| d(a.2) <= radius)
            .map(|a| a.0.to_string())
            .collect()
    }

    /// Where a message puts its walker in its own track's frame (see
    /// [`WalkerBoard::track`]).
    pub(super) fn position(anchor: &mut Option<(f64, f64)>, m: &StateMessage) -> (f64, f64) {
        if let (Some(lat), Some(lon)) = (m.lat, m.lon) {
            let a = *anchor.get_or_insert((lat, lon));
            // East and north of the anchor (flat earth: a building, a block).
            return crate::walk::geo::east_north_m(a, (lat, lon));
        }
        (m.x_m, m.y_m)
    }
}
