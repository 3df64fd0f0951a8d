//! Hand-built cases of `../shared/spec/navsim-pdm.md` §6 (values measured there with the upstream
//! scorer): simulation traces (§6.3) and the straight-road scene of §6.1.

use focusdrive_pdm::geometry::{Point2, Se2};
use focusdrive_pdm::metrics::Version;
use focusdrive_pdm::prepare::PreparedScene;
use focusdrive_pdm::scene::*;
use focusdrive_pdm::score::{ScoreOptions, ScoreResult, Scorer};
use focusdrive_pdm::simulate::simulate;

fn ego(vx: f64) -> EgoState {
    EgoState {
        x: 0.0,
        y: 0.0,
        heading: 0.0,
        vx,
        vy: 0.0,
        ax: 0.0,
        ay: 0.0,
        steering_angle: 0.0,
        steering_rate: 0.0,
        yaw_rate: 0.0,
        yaw_accel: 0.0,
    }
}

fn close(a: f64, b: f64, tol: f64) -> bool {
    (a - b).abs() <= tol
}

#[test]
fn hard_stop_trace_matches_spec() {
    // §6.3: hard stop from 10 m/s, reference all poses at the origin.
    let s = simulate(&ego(10.0), &[Se2::default(); 41]);
    let want1 = [1.0, 0.0, 0.0, 9.696969697, 0.0, -3.0303030303];
    for (i, w) in want1.iter().enumerate() {
        assert!(close(s[1][i], *w, 1e-9), "s1[{i}] = {}", s[1][i]);
    }
    assert!(close(s[2][0], 1.9696969697, 1e-9) && close(s[2][3], 9.2011019284, 1e-9));
    assert!(close(s[2][5], -4.958677686, 1e-9));
    assert!(close(s[40][0], 10.9493931544, 1e-9), "{}", s[40][0]);
    assert!(close(s[40][3], 0.1043625525, 1e-9), "{}", s[40][3]);
    assert!(close(s[40][5], -0.0782661868, 1e-9), "{}", s[40][5]);
}

fn strip(token: &str, layer: MapLayer, y0: f64, y1: f64) -> MapPolygon {
    MapPolygon {
        token: token.into(),
        layer,
        polygon: vec![
            Point2::new(-100.0, y0),
            Point2::new(300.0, y0),
            Point2::new(300.0, y1),
            Point2::new(-100.0, y1),
        ],
    }
}

/// The §6.1 scene: two roadblocks, three lanes (two on route), a straight centreline, ego at
/// 10 m/s, PDM-Closed at 10 m/s, 2 Hz history at 10 m/s.
fn scene_61(scene_type: SceneType, human: Option<Vec<Se2>>) -> Scene {
    let history = [-1.5, -1.0, -0.5]
        .iter()
        .map(|&t| HistoryState {
            t,
            x: 10.0 * t,
            y: 0.0,
            heading: 0.0,
            vx: 10.0,
            vy: 0.0,
            ax: 0.0,
            ay: 0.0,
        })
        .collect();
    Scene {
        token: "spec61".into(),
        log_name: "spec".into(),
        timestamp_us: 1_620_857_889_651_124,
        scene_type,
        ego: ego(10.0),
        pdm_closed: (0..41).map(|k| Se2::new(k as f64, 0.0, 0.0)).collect(),
        human,
        history,
        centerline: (-100..300).map(|x| Point2::new(x as f64, 0.0)).collect(),
        route_lane_ids: vec!["lane_0".into(), "lane_1".into()],
        map: vec![
            strip("rb_fwd", MapLayer::Roadblock, -5.25, 1.75),
            strip("rb_opp", MapLayer::Roadblock, 1.75, 5.25),
            strip("lane_0", MapLayer::Lane, -1.75, 1.75),
            strip("lane_1", MapLayer::Lane, -5.25, -1.75),
            strip("lane_opp", MapLayer::Lane, 1.75, 5.25),
        ],
        frames: vec![Frame::default(); 51],
    }
}

fn cv(speed: f64) -> Vec<Se2> {
    (1..=8)
        .map(|k| Se2::new(0.5 * k as f64 * speed, 0.0, 0.0))
        .collect()
}

fn score(scene: Scene, poses: &[Se2], version: Version) -> ScoreResult {
    scene.validate().expect("valid scene");
    Scorer::new(PreparedScene::new(scene).expect("valid"))
        .score(poses, ScoreOptions::new(version))
        .expect("scored")
}

/// [nc, dac, ddc, tlc, ep, ttc, lk, hc] and EPDMS (/14).
fn check_v2(r: &ScoreResult, want: [f64; 8], epdms: f64) {
    let s = &r.scores;
    let got = [s.nc, s.dac, s.ddc, s.tlc, s.ep, s.ttc, s.lk, s.comfort];
    for (i, (g, w)) in got.iter().zip(want).enumerate() {
        let tol = if i == 4 { 1e-6 } else { 0.0 };
        assert!(close(*g, w, tol), "sub-score {i}: {g} vs {w}");
    }
    assert!(close(r.score, epdms, 1e-6), "epdms {} vs {epdms}", r.score);
}

fn object(kind: ObjectType, x: f64) -> TrackedObject {
    TrackedObject {
        token: "obstacle".into(),
        kind,
        x,
        y: 0.0,
        heading: 0.0,
        length: 4.5,
        width: 2.0,
        vx: 0.0,
        vy: 0.0,
    }
}

#[test]
fn case_a_free_constant_velocity() {
    let r = score(scene_61(SceneType::Synthetic, None), &cv(10.0), Version::V2);
    check_v2(&r, [1.0; 8], 1.0);
}

#[test]
fn case_b_and_c_collisions_with_car_and_cone() {
    for (kind, nc, epdms) in [
        (ObjectType::Vehicle, 0.0, 0.0),
        (ObjectType::TrafficCone, 0.5, 0.32142857142857145),
    ] {
        let mut sc = scene_61(SceneType::Synthetic, None);
        for f in sc.frames.iter_mut() {
            f.objects.push(object(kind, 30.0));
        }
        let r = score(sc, &cv(10.0), Version::V2);
        check_v2(&r, [nc, 1.0, 1.0, 1.0, 1.0, 0.0, 1.0, 1.0], epdms);
    }
}

#[test]
fn case_d_hard_stop_and_e_slow() {
    let r = score(
        scene_61(SceneType::Synthetic, None),
        &[Se2::default(); 8],
        Version::V2,
    );
    check_v2(
        &r,
        [1.0, 1.0, 1.0, 1.0, 0.2737348288612382, 1.0, 1.0, 0.0],
        0.5977624388790136,
    );
    let r = score(scene_61(SceneType::Synthetic, None), &cv(5.0), Version::V2);
    check_v2(
        &r,
        [1.0, 1.0, 1.0, 1.0, 0.6367634773994727, 1.0, 1.0, 1.0],
        0.8702726704998117,
    );
    // §6.2: the same cases under v1.
    let r = score(
        scene_61(SceneType::Synthetic, None),
        &[Se2::default(); 8],
        Version::V1,
    );
    assert!(close(r.score, 0.5307228453588492, 1e-6), "{}", r.score);
    let r = score(scene_61(SceneType::Synthetic, None), &cv(5.0), Version::V1);
    assert!(close(r.score, 0.848651448916447, 1e-6), "{}", r.score);
}

#[test]
fn case_l_red_light_and_l2_filtered_by_human() {
    let red = RedLight {
        id: "lc".into(),
        polygon: vec![
            Point2::new(30.0, -1.75),
            Point2::new(40.0, -1.75),
            Point2::new(40.0, 1.75),
            Point2::new(30.0, 1.75),
        ],
    };
    // The human brakes to a stop at 5 m/s² before the light (L) or runs it (L2).
    let brake: Vec<Se2> = (1..=8)
        .map(|k| {
            let t = (0.5 * k as f64).min(2.0);
            Se2::new(10.0 * t - 2.5 * t * t, 0.0, 0.0)
        })
        .collect();
    for (human, tlc, epdms) in [(brake, 0.0, 0.0), (cv(10.0), 1.0, 1.0)] {
        let mut sc = scene_61(SceneType::Original, Some(human));
        for f in sc.frames.iter_mut() {
            f.red_lights.push(red.clone());
        }
        let r = score(sc, &cv(10.0), Version::V2);
        check_v2(&r, [1.0, 1.0, 1.0, tlc, 1.0, 1.0, 1.0, 1.0], epdms);
        assert_eq!(r.unfiltered.tlc, 0.0, "the agent itself runs the light");
    }
}

#[test]
fn v1_looks_past_the_horizon_for_ttc() {
    // §6.2: a lead car at x = 45 + 2t: TTC = 0 in v1 (51 frames), 1 in v2.
    let mut sc = scene_61(SceneType::Synthetic, None);
    for (k, f) in sc.frames.iter_mut().enumerate() {
        let mut o = object(ObjectType::Vehicle, 45.0 + 2.0 * 0.1 * k as f64);
        o.vx = 2.0;
        f.objects.push(o);
    }
    let r1 = score(sc.clone(), &cv(10.0), Version::V1);
    assert_eq!(r1.scores.ttc, 0.0);
    assert!(close(r1.score, 0.5833333333333334, 1e-6), "{}", r1.score);
    let r2 = score(sc, &cv(10.0), Version::V2);
    assert_eq!(r2.scores.ttc, 1.0);
}

#[test]
fn score_many_equals_one_by_one() {
    let scorer =
        Scorer::new(PreparedScene::new(scene_61(SceneType::Synthetic, None)).expect("valid"));
    let props = [cv(10.0), cv(5.0), vec![Se2::default(); 8], cv(12.0)];
    let refs: Vec<&[Se2]> = props.iter().map(|p| p.as_slice()).collect();
    let opts = ScoreOptions::new(Version::V2);
    let many = scorer.score_many(&refs, opts);
    for (p, m) in props.iter().zip(many) {
        let one = scorer.score(p, opts).expect("scored");
        assert_eq!(m.expect("scored").score, one.score);
    }
}
