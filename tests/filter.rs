//! Filters: delays against their closed forms, exactness, independent lanes, refused
//! parameters (against scipy.signal: python_filter.rs).

use ergostream::pipeline::filter::{butterworth_sos, dc_group_delay, ChannelFilter, FilterKind};
use rand::Rng;

/// Records filtered side by side come out exactly as each filtered alone.
#[test]
fn zero_phase_lanes_are_independent() {
    use rand::SeedableRng;
    let sos = butterworth_sos(6, 2.5, 100.0).unwrap();
    let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(5);
    let records: Vec<Vec<f64>> = (0..7)
        .map(|_| (0..300).map(|_| rng.gen_range(-1.0..1.0)).collect())
        .collect();
    let mut together = records.clone();
    ergostream::pipeline::filter::filtfilt(&sos, &mut together);
    for (alone, t) in records.into_iter().zip(&together) {
        let mut alone = alone;
        ergostream::pipeline::filter::filtfilt(&sos, std::slice::from_mut(&mut alone));
        assert_eq!(&alone, t);
    }
}

/// The paper's filter delays a slow signal by about 1 / (wc sin(pi/12)) = 0.246 s.
#[test]
fn butterworth_delay_matches_its_closed_form() {
    let sos = butterworth_sos(6, 2.5, 100.0).unwrap();
    let delay_s = dc_group_delay(&sos) / 100.0;
    let analog = 1.0 / (std::f64::consts::TAU * 2.5 * (std::f64::consts::PI / 12.0).sin());
    assert!((delay_s - analog).abs() < 0.01 * analog, "{delay_s} vs {analog}");
    // A slow sine comes out shifted by that delay (plus the differencing sample).
    let mut f = ChannelFilter::new(
        FilterKind::Butterworth {
            order: 6,
            cutoff_hz: 2.5,
        },
        1,
        100.0,
    )
    .unwrap();
    let w = std::f64::consts::TAU * 0.05;
    let (mut v, mut r, mut a) = ([0.0], [0.0], [0.0]);
    let mut worst = 0.0f64;
    for k in 0..6000 {
        let t = k as f64 / 100.0;
        f.process(&[(w * t).sin()], &mut v, &mut r, &mut a);
        if t > 20.0 {
            let td = t - f.delay_s();
            worst = worst.max((v[0] - (w * td).sin()).abs());
            worst = worst.max((r[0] - w * (w * td).cos()).abs() / w);
        }
    }
    assert!(worst < 1e-3, "{worst}");
}

/// Quadratics pass through the Savitzky–Golay filter exactly, `L` samples late, with
/// exact first and second derivatives.
#[test]
fn savitzky_golay_is_exact_for_quadratics() {
    for half in [1, 3, 4, 10] {
        let mut f = ChannelFilter::new(
            FilterKind::SavitzkyGolay {
                half_window_s: half as f64 / 100.0,
            },
            2,
            100.0,
        )
        .unwrap();
        assert_eq!(f.delay_samples(), half as f64);
        let p = |t: f64| [1.0 + 2.0 * t - 3.0 * t * t, -0.5 * t];
        let (mut v, mut r, mut a) = ([0.0; 2], [0.0; 2], [0.0; 2]);
        for k in 0..100 {
            let t = k as f64 / 100.0;
            f.process(&p(t), &mut v, &mut r, &mut a);
            if k >= 2 * half {
                let td = t - f.delay_s();
                assert!((v[0] - p(td)[0]).abs() < 1e-11, "value {half} {k}");
                assert!((r[0] - (2.0 - 6.0 * td)).abs() < 1e-9, "rate {half} {k}");
                assert!((a[0] + 6.0).abs() < 1e-6, "acc {half} {k}: {}", a[0]);
                assert!((r[1] + 0.5).abs() < 1e-9 && a[1].abs() < 1e-6);
            }
        }
    }
}

#[test]
fn value_only_push_matches_the_full_push() {
    for kind in [
        FilterKind::SavitzkyGolay { half_window_s: 0.04 },
        FilterKind::Butterworth {
            order: 6,
            cutoff_hz: 2.5,
        },
    ] {
        let mut full = ChannelFilter::new(kind, 2, 100.0).unwrap();
        let mut value_only = full.clone();
        let (mut v, mut r, mut a) = ([0.0; 2], [0.0; 2], [0.0; 2]);
        let (mut w, mut s1, mut s2) = ([0.0; 2], [0.0; 2], [0.0; 2]);
        for k in 0..50 {
            let x = [(k as f64 * 0.3).sin(), k as f64];
            full.process(&x, &mut v, &mut r, &mut a);
            value_only.process_value(&x, &mut w, &mut s1, &mut s2);
            assert!(
                (v[0] - w[0]).abs() < 1e-12 && (v[1] - w[1]).abs() < 1e-12,
                "{kind:?} {k}"
            );
        }
    }
}

#[test]
fn bad_parameters_are_refused() {
    assert!(butterworth_sos(5, 2.5, 100.0).is_err());
    assert!(butterworth_sos(6, 60.0, 100.0).is_err());
    assert!(butterworth_sos(6, 2.5, 0.0).is_err());
    assert!(ChannelFilter::new(FilterKind::SavitzkyGolay { half_window_s: 0.0 }, 1, 100.0).is_err());
    // The same ±40 ms at 1000 Hz is 81 points, 40 samples late.
    let f = ChannelFilter::new(FilterKind::SavitzkyGolay { half_window_s: 0.04 }, 1, 1000.0).unwrap();
    assert_eq!(f.delay_samples(), 40.0);
}
