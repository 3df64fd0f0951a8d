//! Property tests of the geometric and numerical kernels.

use focusdrive_pdm::baseline::to_ego_frame;
use focusdrive_pdm::geometry::{locate_in_ring, normalize_angle, Location, Point2, Se2};
use focusdrive_pdm::interpolate::np_unwrap;
use focusdrive_pdm::savgol::savgol;
use proptest::prelude::*;

fn pose() -> impl Strategy<Value = Se2> {
    (-1e5f64..1e5, -1e5f64..1e5, -10f64..10.0).prop_map(|(x, y, h)| Se2::new(x, y, h))
}

proptest! {
    #[test]
    fn ego_frame_undoes_compose(o in pose(), rx in -100f64..100.0, ry in -100f64..100.0, rh in -3.0f64..3.0) {
        let back = to_ego_frame(o, o.compose(Se2::new(rx, ry, rh)));
        prop_assert!((back.x - rx).abs() < 1e-6 && (back.y - ry).abs() < 1e-6);
        prop_assert!(normalize_angle(back.heading - rh).abs() < 1e-9);
    }

    #[test]
    fn savgol_reproduces_polynomials(c in proptest::collection::vec(-3f64..3.0, 3), w in 3usize..16, n in 16usize..60) {
        // Degree-2 polynomial: exact for any window, value and first derivative (spacing 0.1).
        let f = |t: f64| c[0] + c[1] * t + c[2] * t * t;
        let df = |t: f64| c[1] + 2.0 * c[2] * t;
        let x: Vec<f64> = (0..n).map(|i| f(i as f64 * 0.1)).collect();
        let y = savgol(&x, w, 2, 0, 1.0).expect("valid window");
        let d = savgol(&x, w, 2, 1, 0.1).expect("valid window");
        let h = w / 2;
        for i in 0..n {
            // Interior samples of an even window are evaluated half a sample later (scipy).
            let shift = if w % 2 == 0 && i >= h && i < n - h { 0.5 } else { 0.0 };
            let t = (i as f64 + shift) * 0.1;
            prop_assert!((y[i] - f(t)).abs() < 1e-8, "value {i}: {} vs {}", y[i], f(t));
            prop_assert!((d[i] - df(t)).abs() < 1e-6, "deriv {i}: {} vs {}", d[i], df(t));
        }
    }

    #[test]
    fn vertices_and_edge_midpoints_are_boundary(pts in proptest::collection::vec((-50f64..50.0, -50f64..50.0), 3..8)) {
        let ring: Vec<Point2> = pts.iter().map(|&(x, y)| Point2::new(x, y)).collect();
        for (i, p) in ring.iter().enumerate() {
            prop_assert_eq!(locate_in_ring(*p, &ring), Location::Boundary);
            let q = ring[(i + 1) % ring.len()];
            // Axis-aligned or exactly representable midpoints lie on the edge exactly.
            let m = Point2::new((p.x + q.x) / 2.0, p.y);
            if p.y == q.y {
                prop_assert_eq!(locate_in_ring(m, &ring), Location::Boundary);
            }
        }
    }

    #[test]
    fn unwrap_steps_are_at_most_pi(h in proptest::collection::vec(-10f64..10.0, 2..40)) {
        let u = np_unwrap(&h);
        for w in u.windows(2) {
            prop_assert!((w[1] - w[0]).abs() <= std::f64::consts::PI + 1e-12);
        }
        for (a, b) in u.iter().zip(&h) {
            prop_assert!(normalize_angle(a - b).abs() < 1e-9);
        }
    }
}
