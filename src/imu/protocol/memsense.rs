//! MemSense nIMU binary packets (the layout is in the README's protocol section): a decoder that takes
//! the byte stream in arbitrary chunks, and an encoder (for `pdr feed` and tests).
//!
//! Decoding hunts for the sync (four 0xFF then the size 0x26), checks the checksum, and
//! after a bad one restarts the hunt one byte past the false sync. The 16-bit timer is
//! unwrapped against the previous packet; a timer step of about twice the usual period
//! or more counts the packets missing in between.

use nalgebra::Vector3;
use serde::{Deserialize, Serialize};

use crate::nav::validate::{Invalid, check_finite, check_positive_max};
use crate::nav::{ImuSample, STANDARD_GRAVITY};

pub const PACKET_LEN: usize = 38;
const SYNC: [u8; 4] = [0xFF; 4];
const SIZE: u8 = 0x26;
const MESSAGE_ID: u8 = 0x14;

/// Scale factors; they differ between nIMU models, so they are configuration.
#[derive(Debug, Clone, PartialEq, Deserialize, Serialize)]
#[serde(default, deny_unknown_fields)]
pub struct MemsenseConfig {
    pub timer_s_per_count: f64,
    pub gyro_deg_s_per_count: f64,
    pub accel_g_per_count: f64,
    pub mag_gauss_per_count: f64,
    pub temp_c_per_count: f64,
    pub temp_offset_c: f64,
}

impl Default for MemsenseConfig {
    fn default() -> Self {
        Self {
            timer_s_per_count: 2.1701e-6,
            // The seed paper's unit: +-1200 deg/s and +-10 g over the int16 range.
            gyro_deg_s_per_count: 1200.0 / 32768.0,
            accel_g_per_count: 10.0 / 32768.0,
            mag_gauss_per_count: 8.6975e-5,
            temp_c_per_count: 1.8165e-2,
            temp_offset_c: 25.0,
        }
    }
}

impl MemsenseConfig {
    pub fn validate(&self) -> Result<(), Invalid> {
        for (k, v) in [
            ("timer_s_per_count", self.timer_s_per_count),
            ("gyro_deg_s_per_count", self.gyro_deg_s_per_count),
            ("accel_g_per_count", self.accel_g_per_count),
            ("mag_gauss_per_count", self.mag_gauss_per_count),
            ("temp_c_per_count", self.temp_c_per_count),
        ] {
            check_positive_max(k, v, 1e6)?;
        }
        check_finite("temp_offset_c", self.temp_offset_c)
    }
}

/// One decoded packet.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Decoded {
    /// Time on the unwrapped packet timer, s from the first packet.
    pub sample: ImuSample,
    /// A gyro or accelerometer reading at the int16 limits.
    pub saturated: bool,
    /// Temperatures of the x, y, z gyros, degC (`sample.temp_c` is their mean).
    pub gyro_temps_c: [f64; 3],
    /// Packets missing just before this one (from the timer).
    pub dropped_before: u32,
}

/// What the stream looked like so far.
#[derive(Debug, Clone, Copy, Default, PartialEq, Serialize)]
pub struct DecoderCounters {
    pub bytes: u64,
    pub packets: u64,
    pub bad_checksums: u64,
    /// Restarts of the sync hunt after a false or broken sync.
    pub resyncs: u64,
    /// Bytes skipped while hunting for a sync.
    pub skipped_bytes: u64,
    pub dropped_packets: u64,
    pub saturated: u64,
    /// Valid packets with a message id other than inertial data.
    pub other_messages: u64,
}

#[derive(Debug, Clone)]
pub struct MemsenseDecoder {
    cfg: MemsenseConfig,
    buf: Vec<u8>,
    counters: DecoderCounters,
    last_timer: Option<u16>,
    /// Unwrapped timer counts since the first packet.
    ticks: u64,
    /// Usual timer step between packets (counts), learned from the stream.
    period_ticks: Option<f64>,
}

fn be16(b: &[u8], i: usize) -> i16 {
    i16::from_be_bytes([b[i], b[i + 1]])
}

fn checksum(b: &[u8]) -> u8 {
    b.iter().fold(0u8, |s, x| s.wrapping_add(*x))
}

impl MemsenseDecoder {
    pub fn new(cfg: MemsenseConfig) -> Self {
        Self {
            cfg,
            buf: Vec::with_capacity(4 * PACKET_LEN),
            counters: DecoderCounters::default(),
            last_timer: None,
            ticks: 0,
            period_ticks: None,
        }
    }

    pub fn counters(&self) -> DecoderCounters {
        self.counters
    }

    /// Forgets the timer (after a reconnection the stream starts afresh); the next
    /// packet's time continues from `t0_s`.
    pub fn restart_timer(&mut self) {
        self.last_timer = None;
        self.buf.clear();
    }

    /// Feeds bytes; decoded packets are appended to `out`.
    pub fn push(&mut self, bytes: &[u8], out: &mut Vec<Decoded>) {
        self.counters.bytes += bytes.len() as u64;
        self.buf.extend_from_slice(bytes);
        let mut start = 0;
        loop {
            let rest = &self.buf[start..];
            // Hunt for the sync pattern plus the size byte.
            let Some(pos) = rest.windows(5).position(|w| w[..4] == SYNC && w[4] == SIZE) else {
                // Keep a tail that may be the start of a sync.
                let keep = rest.len().min(4);
                let drop = rest.len() - keep;
                self.counters.skipped_bytes += drop as u64;
                start += drop;
                break;
            };
            if pos > 0 {
                self.counters.skipped_bytes += pos as u64;
            }
            start += pos;
            if self.buf.len() - start < PACKET_LEN {
                break;
            }
            let pkt = &self.buf[start..start + PACKET_LEN];
            if checksum(&pkt[..PACKET_LEN - 1]) != pkt[PACKET_LEN - 1] {
                self.counters.bad_checksums += 1;
                self.counters.resyncs += 1;
                self.counters.skipped_bytes += 1;
                start += 1;
                continue;
            }
            let mut p = [0u8; PACKET_LEN];
            p.copy_from_slice(pkt);
            start += PACKET_LEN;
            if p[6] != MESSAGE_ID {
                self.counters.other_messages += 1;
                continue;
            }
            out.push(self.decode(&p));
        }
        self.buf.drain(..start);
    }

    fn decode(&mut self, p: &[u8; PACKET_LEN]) -> Decoded {
        let c = &self.cfg;
        let timer = u16::from_be_bytes([p[7], p[8]]);
        let mut dropped = 0;
        if let Some(last) = self.last_timer {
            let step = timer.wrapping_sub(last) as u64;
            self.ticks += step;
            match self.period_ticks {
                Some(per) if step as f64 > 1.5 * per => {
                    dropped = ((step as f64 / per).round() as u32).saturating_sub(1);
                }
                Some(per) => {
                    // Follow the usual step slowly (clock drift), ignoring outliers.
                    self.period_ticks = Some(per + 0.05 * (step as f64 - per));
                }
                None if step > 0 => self.period_ticks = Some(step as f64),
                None => {}
            }
        }
        self.last_timer = Some(timer);
        self.counters.packets += 1;
        self.counters.dropped_packets += dropped as u64;
        let raw = |i: usize| be16(p, i);
        let v3 = |i: usize, k: f64| {
            Vector3::new(
                raw(i) as f64 * k,
                raw(i + 2) as f64 * k,
                raw(i + 4) as f64 * k,
            )
        };
        let gyro_rps = v3(13, c.gyro_deg_s_per_count.to_radians());
        let accel_mps2 = v3(19, c.accel_g_per_count * STANDARD_GRAVITY);
        let mag_ut = v3(25, c.mag_gauss_per_count * 100.0);
        let temps =
            [0, 1, 2].map(|k| raw(31 + 2 * k) as f64 * c.temp_c_per_count + c.temp_offset_c);
        let saturated = (13..25)
            .step_by(2)
            .any(|i| matches!(raw(i), i16::MIN | i16::MAX));
        if saturated {
            self.counters.saturated += 1;
        }
        Decoded {
            sample: ImuSample {
                t_s: self.ticks as f64 * c.timer_s_per_count,
                gyro_rps,
                accel_mps2,
                mag_ut: Some(mag_ut),
                temp_c: Some((temps[0] + temps[1] + temps[2]) / 3.0),
            },
            saturated,
            gyro_temps_c: temps,
            dropped_before: dropped,
        }
    }
}

/// Encodes a sample as a packet (values clipped to int16; the timer from `t_s`).
pub fn encode(s: &ImuSample, cfg: &MemsenseConfig, device_id: u8) -> [u8; PACKET_LEN] {
    let mut p = [0u8; PACKET_LEN];
    p[..4].copy_from_slice(&SYNC);
    p[4] = SIZE;
    p[5] = device_id;
    p[6] = MESSAGE_ID;
    let ticks = (s.t_s / cfg.timer_s_per_count).round() as i64;
    let timer = ticks.rem_euclid(65536) as u16;
    p[7..9].copy_from_slice(&timer.to_be_bytes());
    let count = |v: f64, k: f64| -> [u8; 2] {
        let c = (v / k).round().clamp(i16::MIN as f64, i16::MAX as f64) as i16;
        c.to_be_bytes()
    };
    let mut put3 = |at: usize, v: &Vector3<f64>, k: f64| {
        for i in 0..3 {
            p[at + 2 * i..at + 2 * i + 2].copy_from_slice(&count(v[i], k));
        }
    };
    put3(13, &s.gyro_rps, cfg.gyro_deg_s_per_count.to_radians());
    put3(19, &s.accel_mps2, cfg.accel_g_per_count * STANDARD_GRAVITY);
    put3(
        25,
        &s.mag_ut.unwrap_or_else(Vector3::zeros),
        cfg.mag_gauss_per_count * 100.0,
    );
    let t = s.temp_c.unwrap_or(cfg.temp_offset_c) - cfg.temp_offset_c;
    put3(31, &Vector3::new(t, t, t), cfg.temp_c_per_count);
    p[PACKET_LEN - 1] = checksum(&p[..PACKET_LEN - 1]);
    p
}

/// The MemSense nIMU protocol in the registry.
pub struct Memsense;

impl super::ProtocolImpl for Memsense {
    fn device(&self) -> &'static str {
        "MemSense nIMU"
    }
    fn decoder(&self, s: &super::Settings) -> Box<dyn super::Decoder> {
        Box::new(MemsenseDecoder::new(s.memsense.clone()))
    }
    fn encode(&self, sample: &ImuSample, s: &super::Settings) -> Vec<u8> {
        encode(sample, s.memsense, 0xFF).to_vec()
    }
    fn has_mag(&self, _s: &super::Settings) -> bool {
        true
    }
    fn has_temp(&self, _s: &super::Settings) -> bool {
        true
    }
}

impl super::Decoder for MemsenseDecoder {
    fn push(&mut self, bytes: &[u8], out: &mut Vec<super::Decoded>) {
        let mut v = Vec::new();
        MemsenseDecoder::push(self, bytes, &mut v);
        out.extend(v.into_iter().map(|d| super::Decoded {
            sample: d.sample,
            saturated: d.saturated,
        }));
    }
    fn restart(&mut self) {
        self.restart_timer();
    }
    fn counters(&self) -> super::Counters {
        let c = MemsenseDecoder::counters(self);
        super::Counters {
            bytes: c.bytes,
            frames: c.packets,
            bad_checksums: c.bad_checksums,
            resyncs: c.resyncs,
            skipped_bytes: c.skipped_bytes,
            dropped: c.dropped_packets,
            saturated: c.saturated,
            garbled: 0,
            other_messages: c.other_messages,
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use proptest::prelude::*;

    fn sample(k: usize) -> ImuSample {
        let x = k as f64;
        ImuSample {
            t_s: x * 0.005,
            gyro_rps: Vector3::new((x * 0.1).sin(), -0.2, 0.05 * x.cos()),
            accel_mps2: Vector3::new(0.3, -(x * 0.2).cos(), 9.8),
            mag_ut: Some(Vector3::new(20.0, -5.0, 40.0)),
            temp_c: Some(26.0),
        }
    }

    fn stream(n: usize) -> Vec<u8> {
        let cfg = MemsenseConfig::default();
        (0..n)
            .flat_map(|k| encode(&sample(k), &cfg, 0xFF))
            .collect()
    }

    fn decode_all(bytes: &[u8], chunks: &[usize]) -> (Vec<Decoded>, DecoderCounters) {
        let mut d = MemsenseDecoder::new(MemsenseConfig::default());
        let mut out = Vec::new();
        let mut i = 0;
        let mut c = chunks.iter().cycle();
        while i < bytes.len() {
            let n = (*c.next().unwrap_or(&1)).max(1).min(bytes.len() - i);
            d.push(&bytes[i..i + n], &mut out);
            i += n;
        }
        (out, d.counters())
    }

    #[test]
    fn round_trip_to_the_resolution() {
        let (out, c) = decode_all(&stream(300), &[38]);
        assert_eq!(out.len(), 300);
        assert_eq!(c.bad_checksums + c.dropped_packets + c.saturated, 0);
        // Half a count on each axis.
        let cfg = MemsenseConfig::default();
        let gyro_tol = 0.5 * 3f64.sqrt() * cfg.gyro_deg_s_per_count.to_radians() * 1.001;
        let accel_tol = 0.5 * 3f64.sqrt() * cfg.accel_g_per_count * STANDARD_GRAVITY * 1.001;
        for (k, d) in out.iter().enumerate() {
            let s = sample(k);
            assert!((d.sample.t_s - s.t_s).abs() < 3e-6, "{k}");
            assert!((d.sample.gyro_rps - s.gyro_rps).norm() < gyro_tol);
            assert!((d.sample.accel_mps2 - s.accel_mps2).norm() < accel_tol);
            assert!((d.sample.temp_c.unwrap() - 26.0).abs() < 0.01);
        }
        // 300 packets at 5 ms span ten timer wraps: unwrapped.
        assert!((out[299].sample.t_s - 299.0 * 0.005).abs() < 3e-6);
    }

    #[test]
    fn false_sync_in_the_payload_resyncs_one_byte_on() {
        let cfg = MemsenseConfig::default();
        let mut s = sample(5);
        // A gyro x of -1 count is 0xFF 0xFF, next to more 0xFF: a false sync.
        s.gyro_rps = Vector3::new(-cfg.gyro_deg_s_per_count.to_radians(), 0.0, 0.0);
        let mut bytes = stream(5);
        let mut bad = encode(&s, &cfg, 0xFF);
        bad[20] ^= 0x10; // corrupt: bad checksum
        bytes.extend_from_slice(&bad);
        bytes.extend(encode(&sample(6), &cfg, 0xFF));
        let (out, c) = decode_all(&bytes, &[7]);
        assert_eq!(out.len(), 6);
        assert_eq!(c.bad_checksums, 1);
        assert_eq!(c.dropped_packets, 1, "the timer shows the missing packet");
    }

    #[test]
    fn saturation_is_flagged() {
        let mut s = sample(0);
        s.gyro_rps.z = 100.0; // far past +-450 deg/s of 16 bits at this scale
        let p = encode(&s, &MemsenseConfig::default(), 0xFF);
        let (out, c) = decode_all(&p, &[38]);
        assert!(out[0].saturated);
        assert_eq!(c.saturated, 1);
    }

    proptest! {
        #[test]
        fn arbitrary_bytes_never_panic(bytes in proptest::collection::vec(any::<u8>(), 0..2000),
                                       chunk in 1usize..64) {
            let (_out, c) = decode_all(&bytes, &[chunk]);
            prop_assert_eq!(c.bytes, bytes.len() as u64);
        }

        #[test]
        fn any_chunking_gives_the_same_samples(chunks in proptest::collection::vec(1usize..100, 1..20)) {
            let bytes = stream(120);
            let (whole, _) = decode_all(&bytes, &[bytes.len()]);
            let (split, _) = decode_all(&bytes, &chunks);
            prop_assert_eq!(whole, split);
        }

        #[test]
        fn valid_frames_decode_amid_garbage(garbage in proptest::collection::vec(any::<u8>(), 0..200),
                                            at in 0usize..60) {
            let frames = stream(60);
            let mut bytes = frames.clone();
            let cut = (at * PACKET_LEN).min(bytes.len());
            // Garbage between two frames must not lose the frames around it, unless it
            // happens to contain a valid frame of its own (checksums make that rare).
            let g: Vec<u8> = garbage.iter().map(|b| b & 0x7F).collect();
            bytes.splice(cut..cut, g);
            let (out, _) = decode_all(&bytes, &[13]);
            prop_assert_eq!(out.len(), 60);
        }
    }
}
