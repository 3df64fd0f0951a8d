//! The displacement diagnostic (does a planner read the scene?) on constructed trajectories
//! whose distances, distinct count and correlation are known by construction.

use super::world::write_split;
use focusdrive_pdm::geometry::Se2;
use focusdrive_train::plan::{displacement, PlanSet};

fn shifted(poses: &[Se2], dx: f64, dy: f64) -> Vec<Se2> {
    poses
        .iter()
        .map(|p| Se2::new(p.x + dx, p.y + dy, p.heading))
        .collect()
}

#[test]
fn displacement_is_the_mean_distance_from_the_human_over_parsed_scenes() {
    let tmp = tempfile::tempdir().unwrap();
    write_split(tmp.path(), "navtest", 0..4);
    let scenes = PlanSet::read(tmp.path(), "navtest").unwrap().split.scenes;
    let human: Vec<Vec<Se2>> = scenes.iter().map(|s| s.human.clone().unwrap()).collect();
    // Distances 5 (a 3-4-5 shift), 0 (the human's own), none (unparseable) and 1 at every pose.
    let own = [
        Some(shifted(&human[0], 3.0, 4.0)),
        Some(human[1].clone()),
        None,
        Some(shifted(&human[3], 0.0, -1.0)),
    ];
    let refs: Vec<Option<&[Se2]>> = own.iter().map(|t| t.as_deref()).collect();
    let d = displacement(&scenes, &refs);
    assert_eq!(d.scenes, 3, "the unparseable scene is left out");
    assert!((d.ade.unwrap() - 2.0).abs() < 1e-9, "{d:?}");
    assert!((d.fde.unwrap() - 2.0).abs() < 1e-9, "{d:?}");
    assert_eq!(d.distinct, 3);

    let none: Vec<Option<&[Se2]>> = vec![None; scenes.len()];
    let d = displacement(&scenes, &none);
    assert_eq!(
        (d.scenes, d.ade, d.fde, d.final_x_corr),
        (0, None, None, None)
    );
}

#[test]
fn a_template_has_one_distinct_trajectory_and_no_correlation_a_scaled_copy_has_r_one() {
    let tmp = tempfile::tempdir().unwrap();
    write_split(tmp.path(), "navtest", 0..6);
    let scenes = PlanSet::read(tmp.path(), "navtest").unwrap().split.scenes;
    let template: Vec<Se2> = (1..=8).map(|k| Se2::new(k as f64, 0.0, 0.0)).collect();
    let refs: Vec<Option<&[Se2]>> = scenes.iter().map(|_| Some(template.as_slice())).collect();
    let d = displacement(&scenes, &refs);
    assert_eq!((d.scenes, d.distinct, d.final_x_corr), (6, 1, None));

    // Twice the human's forward positions plus one metre: r = 1 exactly in exact arithmetic.
    let scaled: Vec<Vec<Se2>> = scenes
        .iter()
        .map(|s| {
            s.human
                .as_ref()
                .unwrap()
                .iter()
                .map(|p| Se2::new(2.0 * p.x + 1.0, p.y, p.heading))
                .collect()
        })
        .collect();
    let refs: Vec<Option<&[Se2]>> = scaled.iter().map(|t| Some(t.as_slice())).collect();
    let r = displacement(&scenes, &refs).final_x_corr.unwrap();
    assert!((r - 1.0).abs() < 1e-12, "{r}");
}
