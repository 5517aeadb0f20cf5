use super::*;

#[test]
fn armse_aligns_on_the_first_point_past_the_radius() {
    // The truth walks along x; the estimate is the same walk turned 30 degrees and
    // half a metre off sideways from the third point on.
    let truth: Vec<Vector2<f64>> = (0..10).map(|k| Vector2::new(0.5 * k as f64, 0.0)).collect();
    let (s, c) = 30f64.to_radians().sin_cos();
    let pairs: Vec<(Vector2<f64>, Vector2<f64>)> = truth
        .iter()
        .map(|t| (Vector2::new(c * t.x, s * t.x), *t))
        .collect();
    assert!(armse(&pairs, 3).abs() < 1e-12);
    // A constant 0.3 m error along y after alignment: sqrt(0.09 / 2) at every point
    // but the first (which is 0 by construction).
    let shifted: Vec<(Vector2<f64>, Vector2<f64>)> = truth
        .iter()
        .enumerate()
        .map(|(k, t)| (*t + Vector2::new(0.0, if k == 0 { 0.0 } else { 0.3 }), *t))
        .collect();
    // Aligned on the point at 1.0 m: its angle atan(0.3/1.0) is turned away.
    let a = armse(&shifted, 3);
    assert!(a > 0.0 && a < 0.3, "{a}");
    // Never 0.8 m from the start: aligned on the fallback point (here turned by
    // 90 degrees onto the truth, then exact), or no number when that is the start.
    let short = [
        (Vector2::zeros(), Vector2::zeros()),
        (Vector2::new(0.0, 0.1), Vector2::new(0.1, 0.0)),
        (Vector2::new(0.0, 0.2), Vector2::new(0.2, 0.0)),
    ];
    assert!(armse(&short, 1).abs() < 1e-12);
    assert!(armse(&short, 0).is_nan());
    assert!(armse(&short, 7).is_nan());
}
