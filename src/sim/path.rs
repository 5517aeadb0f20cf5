//! Walking paths as "turtle" legs: straights (optionally rising, or stairs) and
//! circular arcs, tangent-continuous. Rectangles with rounded corners, lines,
//! out-and-back walks, figure-eights and custom walks are all lists of legs.

use nalgebra::Vector3;

use std::f64::consts::{PI, TAU};

/// One piece of a path. Turns are counter-clockwise positive (to the left).
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum Leg {
    Straight {
        length_m: f64,
        rise_m: f64,
        /// Stairs: footprints land on treads of this depth, two treads per stride.
        tread_m: Option<f64>,
    },
    Arc {
        radius_m: f64,
        turn_rad: f64,
        rise_m: f64,
    },
    /// The walker stands still here for a while (a door, a crossing).
    Stand { duration_s: f64 },
    /// The walker stands in a lift that moves this far up (down when negative), then
    /// walks out: the path goes on this much higher.
    Lift { height_m: f64 },
}

impl Leg {
    pub fn straight(length_m: f64) -> Self {
        Leg::Straight {
            length_m,
            rise_m: 0.0,
            tread_m: None,
        }
    }

    pub fn arc(radius_m: f64, turn_deg: f64) -> Self {
        Leg::Arc {
            radius_m,
            turn_rad: turn_deg.to_radians(),
            rise_m: 0.0,
        }
    }

    pub fn length_m(&self) -> f64 {
        match *self {
            Leg::Straight { length_m, .. } => length_m,
            Leg::Arc {
                radius_m, turn_rad, ..
            } => radius_m * turn_rad.abs(),
            Leg::Stand { .. } | Leg::Lift { .. } => 0.0,
        }
    }

    /// How much higher the leg ends than it starts, m.
    pub fn rise_m(&self) -> f64 {
        match *self {
            Leg::Straight { rise_m, .. } | Leg::Arc { rise_m, .. } => rise_m,
            Leg::Lift { height_m } => height_m,
            Leg::Stand { .. } => 0.0,
        }
    }

    fn mirrored(self) -> Self {
        match self {
            Leg::Arc {
                radius_m,
                turn_rad,
                rise_m,
            } => Leg::Arc {
                radius_m,
                turn_rad: -turn_rad,
                rise_m,
            },
            s => s,
        }
    }
}

/// A point on the path: position (z up) and heading (rad, CCW from x, accumulated so
/// that it is continuous along the path: a full loop adds 2 pi).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct PathPoint {
    pub position: Vector3<f64>,
    pub heading_rad: f64,
}

#[derive(Debug, Clone, PartialEq)]
pub struct Path {
    legs: Vec<Leg>,
    starts: Vec<PathPoint>,
    end: PathPoint,
}

impl Path {
    /// A path from legs, starting at the origin heading along x.
    pub fn from_legs(legs: Vec<Leg>) -> Self {
        let mut at = PathPoint {
            position: Vector3::zeros(),
            heading_rad: 0.0,
        };
        let mut starts = Vec::with_capacity(legs.len());
        for leg in &legs {
            starts.push(at);
            at = point_on(leg, &at, leg.length_m());
        }
        Self {
            legs,
            starts,
            end: at,
        }
    }

    /// Rectangle of outer size `width_m` x `height_m` with rounded corners, starting in
    /// the middle of the first long side; counter-clockwise.
    pub fn rectangle(width_m: f64, height_m: f64, corner_radius_m: f64) -> Self {
        let r = corner_radius_m;
        let (w, h) = (width_m - 2.0 * r, height_m - 2.0 * r);
        Self::from_legs(vec![
            Leg::straight(w / 2.0),
            Leg::arc(r, 90.0),
            Leg::straight(h),
            Leg::arc(r, 90.0),
            Leg::straight(w),
            Leg::arc(r, 90.0),
            Leg::straight(h),
            Leg::arc(r, 90.0),
            Leg::straight(w / 2.0),
        ])
    }

    /// Out, a U-turn, back beside the outward track, and a U-turn onto the start.
    pub fn out_and_back(length_m: f64, rise_m: f64, turn_radius_m: f64) -> Self {
        Self::from_legs(vec![
            Leg::Straight {
                length_m,
                rise_m,
                tread_m: None,
            },
            Leg::arc(turn_radius_m, 180.0),
            Leg::Straight {
                length_m,
                rise_m: -rise_m,
                tread_m: None,
            },
            Leg::arc(turn_radius_m, 180.0),
        ])
    }

    /// Two circles of radius `radius_m` touching at the start: left loop, right loop.
    pub fn figure_eight(radius_m: f64) -> Self {
        Self::from_legs(vec![Leg::arc(radius_m, 360.0), Leg::arc(radius_m, -360.0)])
    }

    /// The legs, then a left U-turn of `turn_radius_m` (or, with `bulb_radius_m`, the
    /// curb around a cul-de-sac's bulb of that radius), the same walk back on a track
    /// 2 x `turn_radius_m` to the side, and a U-turn onto the start. Left turns of the
    /// outward walk need radii over 2 x `turn_radius_m` (they are inside on the way back).
    /// Stands happen on the way out only.
    pub fn there_and_back(
        legs: &[Leg],
        turn_radius_m: f64,
        bulb_radius_m: Option<f64>,
    ) -> Result<Self, String> {
        let d = 2.0 * turn_radius_m;
        let mut all = legs.to_vec();
        match bulb_radius_m {
            None => all.push(Leg::arc(turn_radius_m, 180.0)),
            Some(big) => all.extend(bulb(big, d)?),
        }
        for leg in legs.iter().rev() {
            if let Leg::Stand { .. } = leg {
                continue;
            }
            all.push(match *leg {
                Leg::Straight {
                    length_m,
                    rise_m,
                    tread_m,
                } => Leg::Straight {
                    length_m,
                    rise_m: -rise_m,
                    tread_m,
                },
                Leg::Arc {
                    radius_m,
                    turn_rad,
                    rise_m,
                } => {
                    let r = radius_m - turn_rad.signum() * d;
                    if r <= 0.0 {
                        return Err(format!(
                            "a left turn of radius {radius_m} m cannot be walked back {d} m \
                             inside it; use a radius over {d} m"
                        ));
                    }
                    Leg::Arc {
                        radius_m: r,
                        turn_rad: -turn_rad,
                        rise_m: -rise_m,
                    }
                }
                Leg::Lift { height_m } => Leg::Lift {
                    height_m: -height_m,
                },
                Leg::Stand { .. } => continue,
            });
        }
        all.push(Leg::arc(turn_radius_m, 180.0));
        Ok(Self::from_legs(all))
    }

    /// The mirror image (left and right turns swapped): clockwise from counter-clockwise.
    pub fn mirrored(&self) -> Self {
        Self::from_legs(self.legs.iter().map(|l| l.mirrored()).collect())
    }

    pub fn legs(&self) -> &[Leg] {
        &self.legs
    }

    pub fn length_m(&self) -> f64 {
        self.legs.iter().map(Leg::length_m).sum()
    }

    pub fn start(&self) -> PathPoint {
        self.starts.first().copied().unwrap_or(self.end)
    }

    pub fn end(&self) -> PathPoint {
        self.end
    }

    /// Whether the path ends where it starts (position within 1 mm).
    pub fn is_closed(&self) -> bool {
        (self.end.position - self.start().position).norm() < 1e-3
    }

    /// The point `s_m` along leg `i`.
    pub fn point(&self, leg: usize, s_m: f64) -> PathPoint {
        match (self.legs.get(leg), self.starts.get(leg)) {
            (Some(l), Some(at)) => point_on(l, at, s_m),
            _ => self.end,
        }
    }
}

fn point_on(leg: &Leg, at: &PathPoint, s: f64) -> PathPoint {
    let len = leg.length_m();
    let dz = if len > 0.0 {
        leg.rise_m() * s / len
    } else {
        0.0
    };
    let psi = at.heading_rad;
    match *leg {
        Leg::Stand { .. } => *at,
        Leg::Lift { height_m } => PathPoint {
            position: at.position + Vector3::new(0.0, 0.0, height_m),
            heading_rad: psi,
        },
        Leg::Straight { .. } => PathPoint {
            position: at.position + Vector3::new(s * psi.cos(), s * psi.sin(), dz),
            heading_rad: psi,
        },
        Leg::Arc {
            radius_m, turn_rad, ..
        } => {
            let sg = turn_rad.signum();
            let h = psi + sg * s / radius_m;
            let c =
                at.position.xy() + sg * radius_m * nalgebra::Vector2::new(-psi.sin(), psi.cos());
            let xy = c + sg * radius_m * nalgebra::Vector2::new(h.sin(), -h.cos());
            PathPoint {
                position: Vector3::new(xy.x, xy.y, at.position.z + dz),
                heading_rad: h,
            }
        }
    }
}

/// Wraps an angle to (-pi, pi].
pub fn wrap_pi(a: f64) -> f64 {
    let w = a.rem_euclid(TAU);
    if w > PI { w - TAU } else { w }
}

/// Around the bulb of a cul-de-sac along its curb: veer right by theta on a radius of
/// half the bulb's, go left around the bulb (radius `radius_m`) by 180 + 2 theta
/// degrees, and veer right by theta again, to leave heading back `d` metres to the left
/// of the way in. By symmetry the exit is at twice the height of the bulb's centre
/// above the way in: 2 (R cos theta - r (1 - cos theta)) = d, so
/// cos theta = (d / 2 + r) / (R + r).
fn bulb(radius_m: f64, d: f64) -> Result<Vec<Leg>, String> {
    let r = radius_m / 2.0;
    let c = (d / 2.0 + r) / (radius_m + r);
    if !(radius_m > 0.0 && (0.0..1.0).contains(&c)) {
        return Err(format!(
            "a bulb of radius {radius_m} m cannot bring the walk back {d} m beside itself"
        ));
    }
    let theta = c.acos().to_degrees();
    Ok(vec![
        Leg::arc(r, -theta),
        Leg::arc(radius_m, 180.0 + 2.0 * theta),
        Leg::arc(r, -theta),
    ])
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn closed_shapes_close() {
        for p in [
            Path::rectangle(31.5, 21.5, 1.0),
            Path::out_and_back(20.0, 2.0, 0.5),
            Path::figure_eight(5.0),
            Path::rectangle(10.0, 6.0, 1.5).mirrored(),
        ] {
            assert!(p.is_closed(), "{:?}", p.end());
            assert!(p.end().position.z.abs() < 1e-9);
        }
        let r = Path::rectangle(31.5, 21.5, 1.0);
        assert!((r.end().heading_rad - TAU).abs() < 1e-12);
        assert!((r.mirrored().end().heading_rad + TAU).abs() < 1e-12);
        let want = 2.0 * (29.5 + 19.5) + TAU;
        assert!((r.length_m() - want).abs() < 1e-9);
    }

    #[test]
    fn there_and_back_returns_to_the_start() {
        let legs = [
            Leg::straight(10.0),
            Leg::arc(2.0, 90.0),
            Leg::Straight {
                length_m: 8.0,
                rise_m: -2.0,
                tread_m: None,
            },
            Leg::arc(3.0, -90.0),
            Leg::straight(5.0),
        ];
        let p = Path::there_and_back(&legs, 0.5, None).unwrap();
        assert!(p.is_closed(), "{:?}", p.end());
        assert!(p.end().position.z.abs() < 1e-9);
        assert!(Path::there_and_back(&[Leg::arc(0.8, 90.0)], 0.5, None).is_err());
        // Around a cul-de-sac's bulb instead of a U-turn: still closed, and the walk
        // turns 360 degrees more in all (the bulb goes round, the U-turn only half).
        let b = Path::there_and_back(&legs, 0.5, Some(12.0)).unwrap();
        assert!(b.is_closed(), "{:?}", b.end());
        let turn = |p: &Path| -> f64 {
            p.legs()
                .iter()
                .map(|l| match l {
                    Leg::Arc { turn_rad, .. } => *turn_rad,
                    _ => 0.0,
                })
                .sum()
        };
        assert!(
            (turn(&b) - turn(&p)).abs() < 1e-9,
            "net turn {} vs {}",
            turn(&b),
            turn(&p)
        );
        assert!(b.length_m() > p.length_m() + 60.0);
        assert!(Path::there_and_back(&legs, 20.0, Some(5.0)).is_err());
    }

    #[test]
    fn arc_points_lie_on_the_circle() {
        let p = Path::from_legs(vec![Leg::arc(2.0, -90.0)]);
        let q = p.point(0, PI);
        assert!((q.position - Vector3::new(2.0, -2.0, 0.0)).norm() < 1e-12);
        assert!((q.heading_rad + PI / 2.0).abs() < 1e-12);
    }
}
