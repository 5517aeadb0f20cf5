//! MicroStrain MIP (3DM-GX3/GX4/GX5, CV5/CV7, GQ7): the IMU ("sensor") data set.
//!
//! From the vendor's public protocol definitions (the MIP SDK, LORD-MicroStrain/mip_sdk:
//! `src/c/mip/definitions/data_sensor.h`, `data_shared.h`, and its packet code):
//! - A packet is `0x75 0x65`, the descriptor set, the payload length, the payload,
//!   and a two-byte Fletcher checksum over everything before it (`ck1 += b; ck2 +=
//!   ck1` over the bytes, sent as ck1 then ck2).
//! - The payload is a run of fields: the field's length (its own two header bytes
//!   included), its descriptor, its data. Multi-byte values are big-endian.
//! - Descriptor set 0x80, the IMU data: 0x04 scaled accelerometer (3 x f32, g), 0x05
//!   scaled gyro (3 x f32, rad/s), 0x06 scaled magnetometer (3 x f32, gauss), 0x07
//!   delta theta (3 x f32, rad) and 0x08 delta velocity (3 x f32, g s) over the
//!   sample period, 0x18 over-range status (u16 bits: accel x/y/z 0x1-0x4, gyro
//!   x/y/z 0x10-0x40), and the timestamps 0xD5 reference time (u64, ns; the shared
//!   field of every data set), 0x12 GPS time (f64 time of week, u16 week, u16 flags)
//!   and 0x0E internal timestamp (u32 counts, older devices).
//!
//! The sample rate comes from the stream: the timestamps, the first of 0xD5, 0x12 and
//! 0x0E that the packets carry. Without any, sample k is at k / `live.rate_hz`.
//! Scaled rate and acceleration are preferred; a device set up for delta theta and
//! delta velocity gives their mean over the period.

use nalgebra::Vector3;
use serde::{Deserialize, Serialize};

use super::{Counters, Decoded, Decoder, PeriodTracker, ProtocolImpl, Settings, find_sync};
use crate::nav::validate::{Invalid, check_range};
use crate::nav::{ImuSample, STANDARD_GRAVITY};

pub const SYNC: [u8; 2] = [0x75, 0x65];
pub const SENSOR_SET: u8 = 0x80;
const ACCEL: u8 = 0x04;
const GYRO: u8 = 0x05;
const MAG: u8 = 0x06;
const DELTA_THETA: u8 = 0x07;
const DELTA_VELOCITY: u8 = 0x08;
const INTERNAL_TIME: u8 = 0x0E;
const GPS_TIME: u8 = 0x12;
const OVERRANGE: u8 = 0x18;
const REFERENCE_TIME: u8 = 0xD5;
const OVERRANGE_ACCEL_GYRO: u16 = 0x0077;

/// `[live.mip]`.
#[derive(Debug, Clone, PartialEq, Deserialize, Serialize)]
#[serde(default, deny_unknown_fields)]
pub struct MipConfig {
    /// Seconds per count of the internal timestamp (0x80, 0x0E), for devices that
    /// send only that one (3DM-GX3/GX4: 62,500 counts a second; check the manual).
    pub internal_tick_s: f64,
}

impl Default for MipConfig {
    fn default() -> Self {
        Self {
            internal_tick_s: 1.0 / 62_500.0,
        }
    }
}

impl MipConfig {
    pub fn validate(&self) -> Result<(), Invalid> {
        check_range("internal_tick_s", self.internal_tick_s, 1e-9..=1.0)
    }
}

/// The Fletcher-16 checksum of MIP: (ck1, ck2).
pub fn checksum(bytes: &[u8]) -> [u8; 2] {
    let (mut a, mut b) = (0u8, 0u8);
    for &x in bytes {
        a = a.wrapping_add(x);
        b = b.wrapping_add(a);
    }
    [a, b]
}

/// Which clock the stream carries (the first one seen is kept).
#[derive(Debug, Clone, Copy, PartialEq)]
enum Clock {
    Reference,
    Gps,
    Internal,
}

pub struct MipDecoder {
    cfg: MipConfig,
    rate_hz: f64,
    buf: Vec<u8>,
    counters: Counters,
    clock: Option<Clock>,
    /// The first timestamp of the stream (times are relative to it), s.
    t0: Option<f64>,
    last_internal: Option<u32>,
    internal_ticks: u64,
    last_t: Option<f64>,
    periods: PeriodTracker,
    /// Samples given without a timestamp.
    untimed: u64,
}

fn f32_at(d: &[u8], i: usize) -> f64 {
    f64::from(f32::from_be_bytes([d[i], d[i + 1], d[i + 2], d[i + 3]]))
}

fn vec3(d: &[u8]) -> Option<Vector3<f64>> {
    (d.len() >= 12).then(|| Vector3::new(f32_at(d, 0), f32_at(d, 4), f32_at(d, 8)))
}

/// The longest packet: 4 header bytes, 255 payload bytes, 2 checksum bytes.
const MAX_PACKET: usize = 4 + 255 + 2;

impl MipDecoder {
    pub fn new(cfg: MipConfig, rate_hz: f64) -> Self {
        Self {
            cfg,
            rate_hz: if rate_hz.is_finite() && rate_hz > 0.0 {
                rate_hz
            } else {
                100.0
            },
            buf: Vec::with_capacity(2 * MAX_PACKET),
            counters: Counters::default(),
            clock: None,
            t0: None,
            last_internal: None,
            internal_ticks: 0,
            last_t: None,
            periods: PeriodTracker::default(),
            untimed: 0,
        }
    }

    /// The fields of one IMU data packet: a sample when it has rate and acceleration.
    fn sample(&mut self, payload: &[u8]) -> Option<Decoded> {
        let (mut accel_g, mut gyro, mut mag, mut dtheta, mut dvel) = (None, None, None, None, None);
        let (mut t_ref, mut t_gps, mut t_int, mut over) = (None, None, None, 0u16);
        let mut i = 0;
        while i < payload.len() {
            let len = usize::from(payload[i]);
            if len < 2 || i + len > payload.len() {
                // A field that runs past the payload: the packet is malformed.
                self.counters.garbled += 1;
                return None;
            }
            let d = &payload[i + 2..i + len];
            match payload[i + 1] {
                ACCEL => accel_g = vec3(d),
                GYRO => gyro = vec3(d),
                MAG => mag = vec3(d),
                DELTA_THETA => dtheta = vec3(d),
                DELTA_VELOCITY => dvel = vec3(d),
                REFERENCE_TIME if d.len() >= 8 => {
                    let ns = u64::from_be_bytes([d[0], d[1], d[2], d[3], d[4], d[5], d[6], d[7]]);
                    t_ref = Some(ns as f64 * 1e-9);
                }
                GPS_TIME if d.len() >= 12 => {
                    let tow = f64::from_be_bytes([d[0], d[1], d[2], d[3], d[4], d[5], d[6], d[7]]);
                    let week = u16::from_be_bytes([d[8], d[9]]);
                    t_gps = Some(f64::from(week) * 604_800.0 + tow);
                }
                INTERNAL_TIME if d.len() >= 4 => {
                    t_int = Some(u32::from_be_bytes([d[0], d[1], d[2], d[3]]));
                }
                OVERRANGE if d.len() >= 2 => over = u16::from_be_bytes([d[0], d[1]]),
                _ => {}
            }
            i += len;
        }
        let t = self.time(t_ref, t_gps, t_int);
        let period = self
            .last_t
            .zip(t)
            .map(|(a, b)| b - a)
            .filter(|dt| *dt > 0.0);
        if let Some(t) = t {
            if let Some(p) = period {
                self.counters.dropped += self.periods.missing(p);
            }
            self.last_t = Some(t);
        }
        let dt = period.unwrap_or(1.0 / self.rate_hz);
        let gyro = gyro.or_else(|| dtheta.map(|v| v / dt))?;
        let accel_g = accel_g.or_else(|| dvel.map(|v| v / dt))?;
        let t_s = match t {
            Some(t) => t,
            None => {
                self.untimed += 1;
                (self.untimed - 1) as f64 / self.rate_hz
            }
        };
        let saturated = over & OVERRANGE_ACCEL_GYRO != 0;
        if saturated {
            self.counters.saturated += 1;
        }
        Some(Decoded {
            sample: ImuSample {
                t_s,
                gyro_rps: gyro,
                accel_mps2: accel_g * STANDARD_GRAVITY,
                mag_ut: mag.map(|m| m * 100.0),
                temp_c: None,
            },
            saturated,
        })
    }

    /// The packet's time, s since the first packet, on the stream's clock.
    fn time(&mut self, t_ref: Option<f64>, t_gps: Option<f64>, t_int: Option<u32>) -> Option<f64> {
        let clock = *self.clock.get_or_insert(match (t_ref, t_gps, t_int) {
            (Some(_), _, _) => Clock::Reference,
            (None, Some(_), _) => Clock::Gps,
            (None, None, Some(_)) => Clock::Internal,
            (None, None, None) => return None,
        });
        let abs = match clock {
            Clock::Reference => t_ref?,
            Clock::Gps => t_gps?,
            Clock::Internal => {
                let c = t_int?;
                // The 32-bit counter wraps: unwrap against the previous packet.
                if let Some(prev) = self.last_internal {
                    self.internal_ticks += u64::from(c.wrapping_sub(prev));
                }
                self.last_internal = Some(c);
                self.internal_ticks as f64 * self.cfg.internal_tick_s
            }
        };
        let t0 = *self.t0.get_or_insert(abs);
        Some(abs - t0)
    }
}

impl Decoder for MipDecoder {
    fn push(&mut self, bytes: &[u8], out: &mut Vec<Decoded>) {
        self.counters.bytes += bytes.len() as u64;
        self.buf.extend_from_slice(bytes);
        let mut at = 0;
        loop {
            let Some(s) = find_sync(&self.buf, at, &SYNC) else {
                // Keep a trailing 0x75: it may be the start of the next sync.
                let keep = usize::from(self.buf.last() == Some(&SYNC[0]));
                let skip = self.buf.len().saturating_sub(keep).saturating_sub(at);
                self.counters.skipped_bytes += skip as u64;
                at = self.buf.len() - keep;
                break;
            };
            self.counters.skipped_bytes += (s - at) as u64;
            if self.buf.len() < s + 4 {
                at = s;
                break;
            }
            let total = 4 + usize::from(self.buf[s + 3]) + 2;
            if self.buf.len() < s + total {
                at = s;
                break;
            }
            let pkt = &self.buf[s..s + total];
            if checksum(&pkt[..total - 2]) != [pkt[total - 2], pkt[total - 1]] {
                // A false sync or a corrupt packet: hunt again one byte on.
                self.counters.bad_checksums += 1;
                self.counters.resyncs += 1;
                at = s + 1;
                continue;
            }
            self.counters.frames += 1;
            let (set, payload) = (pkt[2], pkt[4..total - 2].to_vec());
            if set == SENSOR_SET
                && let Some(d) = self.sample(&payload)
            {
                out.push(d);
            } else {
                self.counters.other_messages += 1;
            }
            at = s + total;
        }
        self.buf.drain(..at.min(self.buf.len()));
    }

    fn restart(&mut self) {
        self.buf.clear();
        self.clock = None;
        self.t0 = None;
        self.last_internal = None;
        self.internal_ticks = 0;
        self.last_t = None;
        self.periods.reset();
        self.untimed = 0;
    }

    fn counters(&self) -> Counters {
        self.counters
    }
}

/// One IMU data packet: reference time, scaled accelerometer and gyro, and the
/// magnetometer when the sample has one.
pub fn encode(s: &ImuSample) -> Vec<u8> {
    let mut p = vec![SYNC[0], SYNC[1], SENSOR_SET, 0];
    let mut field = |desc: u8, data: &[u8]| {
        p.push(2 + data.len() as u8);
        p.push(desc);
        p.extend_from_slice(data);
    };
    let ns = (s.t_s.max(0.0) * 1e9).round() as u64;
    field(REFERENCE_TIME, &ns.to_be_bytes());
    let v3 = |v: &Vector3<f64>| -> Vec<u8> {
        v.iter()
            .flat_map(|x| (*x as f32).to_be_bytes())
            .collect::<Vec<u8>>()
    };
    field(ACCEL, &v3(&(s.accel_mps2 / STANDARD_GRAVITY)));
    field(GYRO, &v3(&s.gyro_rps));
    if let Some(m) = s.mag_ut {
        field(MAG, &v3(&(m / 100.0)));
    }
    p[3] = (p.len() - 4) as u8;
    let ck = checksum(&p);
    p.extend_from_slice(&ck);
    p
}

/// MIP in the registry.
pub struct Mip;

impl ProtocolImpl for Mip {
    fn device(&self) -> &'static str {
        "MicroStrain MIP IMU"
    }
    fn decoder(&self, s: &Settings) -> Box<dyn Decoder> {
        Box::new(MipDecoder::new(s.mip.clone(), s.rate_hz))
    }
    fn encode(&self, sample: &ImuSample, _s: &Settings) -> Vec<u8> {
        encode(sample)
    }
    fn has_mag(&self, _s: &Settings) -> bool {
        true
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn decode(bytes: &[u8]) -> (Vec<Decoded>, Counters) {
        let mut d = MipDecoder::new(MipConfig::default(), 100.0);
        let mut out = Vec::new();
        d.push(bytes, &mut out);
        (out, d.counters())
    }

    /// MicroStrain's own packet test (LORD-MicroStrain/mip_sdk,
    /// test/cpp/packet_interface.cpp, `ACCEL_PKT`): scaled accel (1, 2, -3) g, and a
    /// ping command, with the checksums the SDK computes.
    #[test]
    fn the_sdks_packets_check_out() {
        let accel_pkt = [
            0x75, 0x65, 0x80, 0x0e, 0x0e, 0x04, 0x3f, 0x80, 0x00, 0x00, 0x40, 0x00, 0x00, 0x00,
            0xC0, 0x40, 0x00, 0x00, 0x79, 0xed,
        ];
        assert_eq!(checksum(&accel_pkt[..18]), [0x79, 0xed]);
        let ping = [0x75, 0x65, 0x01, 0x02, 0x02, 0x01, 0xE0, 0xC6];
        assert_eq!(checksum(&ping[..6]), [0xE0, 0xC6]);
        // No gyro in it: a valid packet, but no sample.
        let (out, c) = decode(&accel_pkt);
        assert!(out.is_empty());
        assert_eq!((c.frames, c.bad_checksums, c.other_messages), (1, 0, 1));
        let (out, c) = decode(&ping);
        assert!(out.is_empty());
        assert_eq!((c.frames, c.other_messages), (1, 1));
    }

    /// The SDK's example sensor packet (LORD-MicroStrain/mip_sdk,
    /// examples/cpp/mip_packet/mip_packet_example.cpp, `create_packet_from_buffer`):
    /// reference time, reference time delta, scaled accel and gyro, delta theta and
    /// delta velocity, from a device.
    #[test]
    fn the_sdks_sensor_packet_decodes() {
        let buffer = [
            0x75, 0x65, 0x80, 0x4c, 0x0a, 0xd5, 0x00, 0x00, 0x00, 0x05, 0x5e, 0xe6, 0x7c, 0xc0,
            0x0a, 0xd6, 0x00, 0x00, 0x00, 0x01, 0x4e, 0x43, 0x4a, 0x00, 0x0e, 0x04, 0x3d, 0x9e,
            0xe8, 0x8d, 0x38, 0x7f, 0xdb, 0x00, 0xbf, 0x7a, 0xaf, 0x03, 0x0e, 0x05, 0xbb, 0x0c,
            0x1e, 0x30, 0xbb, 0x57, 0x2e, 0x68, 0xbb, 0xaa, 0x24, 0xae, 0x0e, 0x07, 0xbc, 0x8a,
            0xac, 0x80, 0xbc, 0x72, 0xc5, 0x0e, 0xbc, 0xc4, 0xe2, 0xc1, 0x0e, 0x08, 0x3e, 0xee,
            0x3d, 0x9f, 0xbd, 0x66, 0xda, 0xdd, 0xc0, 0xaf, 0xde, 0xf5, 0x91, 0x96,
        ];
        let (out, c) = decode(&buffer);
        assert_eq!((c.frames, c.bad_checksums), (1, 0));
        assert_eq!(out.len(), 1);
        let s = out[0].sample;
        // Accel (0.0776, 1.5e-5, -0.979) g: a device lying nearly level, z down.
        let a = s.accel_mps2 / STANDARD_GRAVITY;
        assert!((a.x - 0.077592).abs() < 1e-5, "{a}");
        assert!(a.y.abs() < 1e-4 && (a.z + 0.979233).abs() < 1e-5, "{a}");
        assert!((a.norm() - 0.982).abs() < 0.001);
        // Gyro: a few mrad/s of bias.
        assert!(s.gyro_rps.norm() < 0.01, "{}", s.gyro_rps);
        assert!((s.gyro_rps.x + 0.002137).abs() < 1e-5, "{}", s.gyro_rps);
        assert_eq!(s.t_s, 0.0);
    }

    #[test]
    fn encoded_samples_decode_with_their_rate_and_losses() {
        let mut bytes = Vec::new();
        for k in 0..50 {
            if k == 20 || k == 21 {
                continue; // two packets lost
            }
            let s = ImuSample {
                t_s: 10.0 + k as f64 / 200.0,
                gyro_rps: Vector3::new(0.1, -0.2, 0.3 * k as f64),
                accel_mps2: Vector3::new(0.5, 0.0, 9.8),
                mag_ut: Some(Vector3::new(20.0, 0.0, -40.0)),
                temp_c: None,
            };
            bytes.extend(encode(&s));
        }
        // A false sync and garbage in front, the stream cut into odd chunks.
        let mut stream = vec![0x75, 0x65, 0x80, 0x10, 0x00, 0x42];
        stream.extend(&bytes);
        let mut d = MipDecoder::new(MipConfig::default(), 100.0);
        let mut out = Vec::new();
        for chunk in stream.chunks(7) {
            d.push(chunk, &mut out);
        }
        let c = d.counters();
        assert_eq!(out.len(), 48);
        assert_eq!(c.dropped, 2);
        assert!((out[1].sample.t_s - 0.005).abs() < 1e-9);
        assert!((out[47].sample.t_s - 49.0 / 200.0).abs() < 1e-9);
        let s = out[47].sample;
        assert!((s.gyro_rps.z - 0.3 * 49.0).abs() < 1e-5);
        assert!((s.accel_mps2.z - 9.8).abs() < 1e-5);
        assert!((s.mag_ut.unwrap().z + 40.0).abs() < 1e-4);
    }
}
