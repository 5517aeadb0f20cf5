//! The foot's motion along a path: footprints, a stride timeline, and the exact state of
//! the boot-mounted sensor at any instant.
//!
//! Per stride the foot rests flat (stance), lifts heel first (pitch toes-down up to the
//! toe-off pitch), swings forward with clearance, pitches toes-up before the heel strike
//! and lands flat on the next footprint, turning from the old footprint's heading to the
//! new one on the way. Every profile is C2 in time, written with [`Jet`]s, so the body
//! rates and the specific force (gravity included) are exact derivatives.

use super::lift::{LIFT_WAIT_AFTER_S, LIFT_WAIT_BEFORE_S, Ride, RideAt};
use nalgebra::{Rotation3, UnitQuaternion, Vector3};

use super::jet::Jet;
use super::noise::Xorshift64;
use super::path::{Leg, Path, PathPoint};
use crate::nav::STANDARD_GRAVITY;

use std::f64::consts::{PI, TAU};

/// How the walker walks.
#[derive(Debug, Clone, PartialEq)]
pub struct Gait {
    pub speed_mps: f64,
    /// Steps (both feet) per minute; the instrumented foot makes half as many strides.
    pub cadence_spm: f64,
    /// Fraction of the stride the sole is flat and at rest.
    pub stance_fraction: f64,
    pub clearance_m: f64,
    /// Peak toes-down pitch after heel-off, deg.
    pub toe_off_pitch_deg: f64,
    /// Peak toes-up pitch before the heel strike, deg.
    pub heel_strike_pitch_deg: f64,
    /// Peak roll of the swing, deg.
    pub swing_roll_deg: f64,
    /// The foot points this far out (to the right: the instrumented foot is the right one).
    pub toe_out_deg: f64,
    /// The foot's track is this far right of the path.
    pub foot_offset_m: f64,
    /// Stride-to-stride variation (1 sigma): duration fraction, placement m, heading deg.
    pub timing_jitter: f64,
    pub placement_jitter_m: f64,
    pub heading_jitter_deg: f64,
}

impl Gait {
    /// A plausible gait for a speed: cadence, stance share and foot pitch follow it
    /// (at 1.8 m/s the foot pitches about 75 degrees at toe-off). Above 2.5 m/s it is a
    /// run: the cadence jumps to a runner's 160-190 steps a minute, and the foot rests
    /// only for the shortest stance share (the rest of the contact rolls).
    pub fn for_speed(speed_mps: f64) -> Self {
        let cadence_spm = if speed_mps > 2.5 {
            (160.0 + 12.0 * (speed_mps - 2.5)).min(190.0)
        } else {
            (70.0 + 30.0 * speed_mps).clamp(60.0, 150.0)
        };
        Self {
            speed_mps,
            cadence_spm,
            stance_fraction: (0.42 - 0.12 * speed_mps).clamp(0.12, 0.4),
            clearance_m: 0.12,
            toe_off_pitch_deg: (30.0 + 25.0 * speed_mps).min(85.0),
            heel_strike_pitch_deg: 20.0,
            swing_roll_deg: 4.0,
            toe_out_deg: 6.0,
            foot_offset_m: 0.1,
            timing_jitter: 0.02,
            placement_jitter_m: 0.01,
            heading_jitter_deg: 1.5,
        }
    }

    pub fn stride_period_s(&self) -> f64 {
        120.0 / self.cadence_spm
    }

    pub fn stride_length_m(&self) -> f64 {
        self.speed_mps * self.stride_period_s()
    }
}

/// The boot at rest on a footprint.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct FootPose {
    pub position: Vector3<f64>,
    /// Continuous (unwrapped) heading, rad.
    pub heading_rad: f64,
}

/// One swing from footprint to footprint.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Stride {
    pub lift_s: f64,
    pub land_s: f64,
    pub from: FootPose,
    pub to: FootPose,
    pub toe_off_pitch_rad: f64,
    pub heel_strike_pitch_rad: f64,
    pub roll_rad: f64,
    pub clearance_m: f64,
}

/// The true state of the sensor at one instant.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct TruthState {
    pub t_s: f64,
    pub position_n: Vector3<f64>,
    pub velocity_n: Vector3<f64>,
    /// Sensor to navigation frame.
    pub attitude_ns: UnitQuaternion<f64>,
    /// Angular rate, rad/s, sensor axes.
    pub gyro_rps: Vector3<f64>,
    /// Specific force, m/s^2, sensor axes (gravity included).
    pub accel_mps2: Vector3<f64>,
    pub stance: bool,
}

/// What is walked: the path, how often, and the standstills.
#[derive(Debug, Clone, PartialEq)]
pub struct WalkPlan {
    pub path: Path,
    pub loops: usize,
    pub start_still_s: f64,
    /// Standing still after each loop (the last one included).
    pub loop_still_s: f64,
}

/// The complete foot motion of a walk.
#[derive(Debug, Clone, PartialEq)]
pub struct FootMotion {
    start: FootPose,
    strides: Vec<Stride>,
    duration_s: f64,
    /// Sensor to boot (the mounting).
    mount_bs: Rotation3<f64>,
    /// Lift rides, in time order (the foot stands on the lift's floor).
    rides: Vec<Ride>,
}

impl FootMotion {
    /// Lays out footprints along the path and times the strides. `rng` drives the
    /// stride-to-stride variation (and nothing else), so a seed fixes the walk.
    pub fn plan(
        plan: &WalkPlan,
        gait: &Gait,
        mount_bs: Rotation3<f64>,
        rng: &mut Xorshift64,
    ) -> Self {
        let nominal = gait.stride_length_m().max(0.1);
        let toe_out = gait.toe_out_deg.to_radians();
        let foot = |pt: &PathPoint, jitter: bool, rng: &mut Xorshift64| {
            let right = Vector3::new(pt.heading_rad.sin(), -pt.heading_rad.cos(), 0.0);
            let mut position = pt.position + right * gait.foot_offset_m;
            let mut heading_rad = pt.heading_rad - toe_out;
            if jitter {
                position.x += gait.placement_jitter_m * rng.gauss();
                position.y += gait.placement_jitter_m * rng.gauss();
                heading_rad += gait.heading_jitter_deg.to_radians() * rng.gauss();
            }
            FootPose {
                position,
                heading_rad,
            }
        };
        // Footprints of one loop (the start excluded), each leg in equal strides.
        let path = &plan.path;
        let mut start_stand = 0.0;
        // Lift rides at the start, before the first footprint: (after s, height).
        let mut start_rides: Vec<RideAt> = Vec::new();
        // (footprint, standing time after it, rides while standing there).
        let mut loop_points: Vec<(PathPoint, f64, Vec<RideAt>)> = Vec::new();
        for (i, leg) in path.legs().iter().enumerate() {
            if let Leg::Stand { duration_s } = leg {
                match loop_points.last_mut() {
                    Some(last) => last.1 += duration_s,
                    None => start_stand += duration_s,
                }
                continue;
            }
            if let Leg::Lift { height_m } = *leg {
                let d = Ride::new(0.0, height_m).duration_s();
                let (stand, rides) = match loop_points.last_mut() {
                    Some(last) => (&mut last.1, &mut last.2),
                    None => (&mut start_stand, &mut start_rides),
                };
                rides.push((*stand + LIFT_WAIT_BEFORE_S, height_m));
                *stand += LIFT_WAIT_BEFORE_S + d + LIFT_WAIT_AFTER_S;
                continue;
            }
            let len = leg.length_m();
            if len < 1e-9 {
                continue;
            }
            let per = match leg {
                Leg::Straight {
                    tread_m: Some(t), ..
                } => 2.0 * t,
                _ => nominal,
            };
            let n = ((len / per).round() as usize).max(1);
            for k in 1..=n {
                loop_points.push((path.point(i, len * k as f64 / n as f64), 0.0, Vec::new()));
            }
        }
        let start = foot(&path.start(), false, rng);
        let mut strides = Vec::new();
        let mut rides = Vec::new();
        let mut at = start;
        for (after, h) in &start_rides {
            rides.push(Ride::new(plan.start_still_s + after, *h));
            at.position.z += h;
        }
        let mut t = plan.start_still_s + start_stand;
        let period = gait.stride_period_s();
        let closed = path.is_closed();
        for l in 0..plan.loops.max(1) {
            let turn = (path.end().heading_rad - path.start().heading_rad) * l as f64;
            let offset = if closed {
                Vector3::zeros()
            } else {
                (path.end().position - path.start().position) * l as f64
            };
            let last = loop_points.len().saturating_sub(1);
            let mut prev_pt = path.start();
            for (k, (pt, stand_s, at_rides)) in loop_points.iter().enumerate() {
                let shifted = PathPoint {
                    position: pt.position + offset,
                    heading_rad: pt.heading_rad + turn,
                };
                let to = foot(&shifted, k != last, rng);
                let len = (pt.position - prev_pt.position).xy().norm();
                prev_pt = *pt;
                let tp = period * (1.0 + gait.timing_jitter * rng.gauss()).clamp(0.7, 1.3);
                let stance = gait.stance_fraction * tp;
                let swing = tp - stance;
                let scale = (len / nominal).clamp(0.4, 1.0);
                let amp = 1.0 + 0.05 * rng.gauss();
                strides.push(Stride {
                    lift_s: t,
                    land_s: t + swing,
                    from: at,
                    to,
                    toe_off_pitch_rad: gait.toe_off_pitch_deg.to_radians() * scale * amp,
                    heel_strike_pitch_rad: gait.heel_strike_pitch_deg.to_radians() * scale * amp,
                    roll_rad: gait.swing_roll_deg.to_radians() * amp,
                    clearance_m: gait.clearance_m + (to.position.z - at.position.z).abs(),
                });
                // Rides start once the natural stance is over.
                for (after, h) in at_rides {
                    rides.push(Ride::new(t + swing + stance + after, *h));
                }
                t += tp + stand_s;
                at = to;
                at.position.z += at_rides.iter().map(|r| r.1).sum::<f64>();
            }
            // The last stance merges into the standstill after the loop.
            if let Some(s) = strides.last() {
                t = s.land_s + plan.loop_still_s.max(gait.stance_fraction * period);
            }
        }
        Self {
            start,
            strides,
            duration_s: t,
            mount_bs,
            rides,
        }
    }

    /// The lift rides, in time order.
    pub fn rides(&self) -> &[Ride] {
        &self.rides
    }

    pub fn duration_s(&self) -> f64 {
        self.duration_s
    }

    pub fn strides(&self) -> &[Stride] {
        &self.strides
    }

    pub fn start(&self) -> FootPose {
        self.start
    }

    /// Where the foot rests at the end.
    pub fn end(&self) -> FootPose {
        self.strides.last().map_or(self.start, |s| s.to)
    }

    /// The intervals the foot is at rest, [from, to] in s, in time order.
    pub fn stance_intervals(&self) -> Vec<(f64, f64)> {
        let mut v = Vec::with_capacity(self.strides.len() + 1);
        let mut from = 0.0;
        for s in &self.strides {
            v.push((from, s.lift_s));
            from = s.land_s;
        }
        v.push((from, self.duration_s));
        v
    }

    /// Footprint waypoints: (time, position) once per stance, the start included. The
    /// time is mid-stance (for the start, just before the first lift).
    pub fn footprints(&self) -> Vec<(f64, Vector3<f64>)> {
        let iv = self.stance_intervals();
        let mut poses = vec![self.start];
        poses.extend(self.strides.iter().map(|s| s.to));
        iv.iter()
            .zip(poses)
            .enumerate()
            .map(|(k, ((a, b), p))| {
                let t = if k == 0 {
                    b - (0.5 * (b - a)).min(0.1)
                } else {
                    0.5 * (a + b)
                };
                (t, p.position)
            })
            .collect()
    }

    /// Horizontal length of the footprint polyline, m.
    pub fn path_length_m(&self) -> f64 {
        self.strides
            .iter()
            .map(|s| (s.to.position - s.from.position).xy().norm())
            .sum()
    }

    /// The exact state at time `t_s`.
    pub fn state_at(&self, t_s: f64) -> TruthState {
        let i = self.strides.partition_point(|s| s.lift_s <= t_s);
        let swing = i
            .checked_sub(1)
            .and_then(|k| self.strides.get(k))
            .filter(|s| t_s < s.land_s);
        let (pos, vel, acc, euler, rates) = match swing {
            Some(s) => swing_kinematics(s, t_s),
            None => {
                let prev = i.checked_sub(1).and_then(|k| self.strides.get(k));
                let rest = prev.map_or(self.start, |s| s.to);
                // Standing on a lift's floor: the rides since this footprint move it.
                let since = prev.map_or(f64::NEG_INFINITY, |s| s.land_s);
                let (mut dz, mut vz, mut az) = (0.0, 0.0, 0.0);
                let first = self.rides.partition_point(|r| r.start_s < since);
                for r in self.rides[first..].iter().take_while(|r| r.start_s <= t_s) {
                    let (d, v, a) = r.at(t_s);
                    (dz, vz, az) = (dz + d, vz + v, az + a);
                }
                (
                    rest.position + Vector3::new(0.0, 0.0, dz),
                    Vector3::new(0.0, 0.0, vz),
                    Vector3::new(0.0, 0.0, az),
                    Vector3::new(0.0, 0.0, rest.heading_rad),
                    Vector3::zeros(),
                )
            }
        };
        let (phi, theta, psi) = (euler.x, euler.y, euler.z);
        let c_nb = Rotation3::from_euler_angles(phi, theta, psi);
        // Body rates from ZYX Euler rates.
        let (sp, cp) = phi.sin_cos();
        let (st, ct) = theta.sin_cos();
        let w_b = Vector3::new(
            rates.x - rates.z * st,
            rates.y * cp + rates.z * ct * sp,
            -rates.y * sp + rates.z * ct * cp,
        );
        let f_b = c_nb.transpose() * (acc + Vector3::new(0.0, 0.0, STANDARD_GRAVITY));
        let s_b = self.mount_bs.transpose();
        TruthState {
            t_s,
            position_n: pos,
            velocity_n: vel,
            attitude_ns: UnitQuaternion::from_rotation_matrix(&(c_nb * self.mount_bs)),
            gyro_rps: s_b * w_b,
            accel_mps2: s_b * f_b,
            stance: swing.is_none(),
        }
    }
}

/// u - sin(2 pi u) / (2 pi): 0 to 1 with zero velocity and acceleration at both ends.
fn ease(u: Jet) -> Jet {
    u - (u * TAU).sin() * (1.0 / TAU)
}

/// ((1 - cos 2 pi u) / 2)^2: a bump 0 -> 1 -> 0, flat to second order at the ends.
fn lift(u: Jet) -> Jet {
    (((u * TAU).cos() - 1.0) * -0.5).square()
}

/// sin^4(pi v^late) on v in [a, b] rescaled, zero outside: a C2 (in fact C3) bump,
/// peaking later and ending quicker for `late` > 1.
fn bump(u: Jet, a: f64, b: f64, late: i32) -> Jet {
    let v = (u - a) * (1.0 / (b - a));
    if v.v <= 0.0 || v.v >= 1.0 {
        return Jet::constant(0.0);
    }
    (powi(v, late) * PI).sin().square().square()
}

type Kinematics = (
    Vector3<f64>,
    Vector3<f64>,
    Vector3<f64>,
    Vector3<f64>,
    Vector3<f64>,
);

/// `ease` on [a, b] of u: 0 before a, 1 after b; `late` > 1 skews it towards the end
/// (a slow start, a quick stop).
fn ease_on(u: Jet, a: f64, b: f64, late: i32) -> Jet {
    let v = (u - a) * (1.0 / (b - a));
    if v.v <= 0.0 {
        Jet::constant(0.0)
    } else if v.v >= 1.0 {
        Jet::constant(1.0)
    } else {
        ease(powi(v, late))
    }
}

fn powi(v: Jet, k: i32) -> Jet {
    (1..k).fold(v, |acc, _| acc * v)
}

/// `lift` on [a, b] of u, zero outside.
fn lift_on(u: Jet, a: f64, b: f64) -> Jet {
    let v = (u - a) * (1.0 / (b - a));
    if v.v <= 0.0 || v.v >= 1.0 {
        Jet::constant(0.0)
    } else {
        lift(v)
    }
}

/// Rz(yaw) Ry(pitch) Rx(roll) r, with derivatives.
fn rotate(roll: Jet, pitch: Jet, yaw: Jet, r: [Jet; 3]) -> [Jet; 3] {
    let (sp, cp) = (roll.sin(), roll.cos());
    let a = [r[0], cp * r[1] - sp * r[2], sp * r[1] + cp * r[2]];
    let (st, ct) = (pitch.sin(), pitch.cos());
    let b = [ct * a[0] + st * a[2], a[1], ct * a[2] - st * a[0]];
    let (sy, cy) = (yaw.sin(), yaw.cos());
    [cy * b[0] - sy * b[1], sy * b[0] + cy * b[1], b[2]]
}

/// The sensor sits this far from the toe and from the heel (boot axes, m): heel-off
/// rotates the boot about the toe, the heel strike about the heel.
const FROM_TOE: [f64; 3] = [-0.18, 0.0, 0.06];
const FROM_HEEL: [f64; 3] = [0.08, 0.0, 0.06];

/// Position, velocity, acceleration, Euler angles (roll, pitch, yaw) and their rates.
/// The swing's phase u runs 0..1: heel-off about the toe first (the foot stays put
/// until u = 0.12), the carry forward with clearance, and the foot flattening about
/// the heel after the heel strike at u = 0.9.
fn swing_kinematics(s: &Stride, t: f64) -> Kinematics {
    let dur = s.land_s - s.lift_s;
    let u = Jet::linear((t - s.lift_s) / dur, 1.0 / dur);
    // The carry forward peaks late and stops quickly, as a heel strike does.
    let e = ease_on(u, 0.12, 0.9, 2);
    let d = s.to.position - s.from.position;
    let yaw = e * (s.to.heading_rad - s.from.heading_rad) + s.from.heading_rad;
    // Toes down after heel-off; toes up for the heel strike, then a quick foot slap.
    let pitch = bump(u, 0.0, 0.6, 1) * s.toe_off_pitch_rad
        - bump(u, 0.45, 1.0, 3) * s.heel_strike_pitch_rad;
    let roll = bump(u, 0.1, 0.9, 1) * s.roll_rad;
    // The lever from the pivot to the sensor, blended from the toe to the heel.
    let w = ease_on(u, 0.3, 0.7, 1);
    let r: [Jet; 3] = std::array::from_fn(|i| w * (FROM_HEEL[i] - FROM_TOE[i]) + FROM_TOE[i]);
    let tilted = rotate(roll, pitch, yaw, r);
    let flat = rotate(Jet::constant(0.0), Jet::constant(0.0), yaw, r);
    let x = e * d.x + s.from.position.x + tilted[0] - flat[0];
    let y = e * d.y + s.from.position.y + tilted[1] - flat[1];
    let z =
        e * d.z + lift_on(u, 0.12, 0.9) * s.clearance_m + s.from.position.z + tilted[2] - flat[2];
    (
        Vector3::new(x.v, y.v, z.v),
        Vector3::new(x.d, y.d, z.d),
        Vector3::new(x.dd, y.dd, z.dd),
        Vector3::new(roll.v, pitch.v, yaw.v),
        Vector3::new(roll.d, pitch.d, yaw.d),
    )
}

#[cfg(test)]
mod tests {
    use super::*;

    fn rectangle_walk() -> FootMotion {
        let plan = WalkPlan {
            path: Path::rectangle(12.0, 8.0, 1.0),
            loops: 2,
            start_still_s: 3.0,
            loop_still_s: 3.0,
        };
        FootMotion::plan(
            &plan,
            &Gait::for_speed(1.2),
            Rotation3::identity(),
            &mut Xorshift64::new(1),
        )
    }

    #[test]
    fn rates_and_forces_are_the_trajectorys_derivatives() {
        let m = rectangle_walk();
        let s = m.strides()[5];
        let h = 1e-5;
        for k in 1..20 {
            // Off the phase boundaries (0.12, 0.3, ...), where the jerk steps.
            let t = s.lift_s + (s.land_s - s.lift_s) * (k as f64 + 0.37) / 20.0;
            let a = m.state_at(t - h);
            let b = m.state_at(t + h);
            let c = m.state_at(t);
            // Velocity is the derivative of position.
            let v = (b.position_n - a.position_n) / (2.0 * h);
            assert!((v - c.velocity_n).norm() < 1e-6);
            // The gyro integrates to the attitude change.
            let dq = a.attitude_ns.inverse() * b.attitude_ns;
            let w = dq.scaled_axis() / (2.0 * h);
            assert!((w - c.gyro_rps).norm() < 1e-5, "{w} {}", c.gyro_rps);
            // Specific force is acceleration minus gravity, in sensor axes.
            let acc = (b.velocity_n - a.velocity_n) / (2.0 * h);
            let f_n = c.attitude_ns * c.accel_mps2 - Vector3::new(0.0, 0.0, STANDARD_GRAVITY);
            assert!((acc - f_n).norm() < 1e-5, "{acc} {f_n}");
        }
    }

    #[test]
    fn the_walk_closes_and_rests_between_strides() {
        let m = rectangle_walk();
        assert!((m.end().position - m.start().position).norm() < 1e-9);
        let st = m.state_at(m.strides()[3].land_s + 0.01);
        assert!(st.stance && st.gyro_rps.norm() < 1e-12 && st.velocity_n.norm() < 1e-12);
        let perimeter = 2.0 * (10.0 + 6.0) + TAU;
        assert!((m.path_length_m() / (2.0 * perimeter) - 1.0).abs() < 0.05);
        // Pitch past 60 degrees at a brisk pace.
        let max_pitch = (0..2000)
            .map(|k| {
                let s = m.strides()[4];
                let t = s.lift_s + (s.land_s - s.lift_s) * k as f64 / 2000.0;
                let (_, p, _) = m.state_at(t).attitude_ns.euler_angles();
                p.abs()
            })
            .fold(0.0, f64::max);
        assert!(max_pitch.to_degrees() > 50.0, "{}", max_pitch.to_degrees());
    }
}
