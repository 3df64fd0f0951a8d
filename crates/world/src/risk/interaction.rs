//! Interaction cues on recorded trajectories: post-encroachment time and path entry.
//!
//! What it is: the third physical cue of the focus screening (App. A.3.1, "interaction risk
//! assessment"), computed on the *recorded* futures of the ego and of another road user,
//! both given as timed poses in one frame (the ego frame at t0):
//!
//! * **post-encroachment time** (Allen, Shin and Cooper 1978): the time between the first
//!   user leaving a conflict area and the second entering it. With bodies as discs on
//!   sampled trajectories we use its discrete form, the smallest `|t_ego − t_other|` over
//!   the sample pairs whose positions are closer than the sum of the radii ([`Encroachment`];
//!   0 means both were there at once). The order tells who went first;
//! * **path entry**: the first sample at which another user's recorded track enters a
//!   corridor around a path (the ego's route ahead) after being outside it at its first
//!   sample, and how it enters — [`ConflictKind::Crossing`], [`ConflictKind::Merging`] or
//!   [`ConflictKind::Oncoming`] by the angle between its heading and the path's tangent.
//!   This catches the yielding cases that the post-encroachment time misses: an ego that
//!   stops for a crossing pedestrian never reaches the conflict area in its recording.
//!
//! Both are plain geometry: thresholds and scores belong to the caller (the annotation
//! screening keeps them in its configuration; [`TAU_PET`] and [`CROSSING_ANGLE`] are the
//! defaults). What it is not: a prediction — nothing here extrapolates a trajectory.

use crate::geometry::{wrap_angle, Path, Pose, V2};

/// Post-encroachment time below which an interaction is flagged by default, s (ours: the
/// conflict-severity literature flags 1–1.5 s; we take the upper end).
pub const TAU_PET: f64 = 1.5;
/// Angle between a user's heading and the path tangent above which its entry is a crossing
/// rather than a merge, rad (45°).
pub(crate) const CROSSING_ANGLE: f64 = std::f64::consts::FRAC_PI_4;
/// Angle above which an entry is oncoming rather than crossing, rad (135°).
pub(crate) const ONCOMING_ANGLE: f64 = 3.0 * std::f64::consts::FRAC_PI_4;

/// A pose at a time: `t` in seconds from t0, the pose in a frame shared by all tracks.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct TimedPose {
    /// Time, s.
    pub t: f64,
    /// Position (m) and heading (rad).
    pub pose: Pose,
}

/// The closest approach in time of two users at a shared place.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Encroachment {
    /// Post-encroachment time `|t_ego − t_other|`, s.
    pub pet: f64,
    /// When the ego was at the conflict place, s.
    pub t_ego: f64,
    /// When the other user was there, s.
    pub t_other: f64,
    /// The ego's position at `t_ego`.
    pub point: V2,
}

/// The discrete post-encroachment time of two recorded tracks whose bodies are discs of
/// summed radius `radius` (m); `None` when the tracks never come that close.
///
/// Ties in `pet` keep the earliest ego sample, then the earliest other sample.
pub fn post_encroachment_time(
    ego: &[TimedPose],
    other: &[TimedPose],
    radius: f64,
) -> Option<Encroachment> {
    let mut best: Option<Encroachment> = None;
    for e in ego {
        for o in other {
            if e.pose.pos().dist(o.pose.pos()) >= radius {
                continue;
            }
            let pet = (e.t - o.t).abs();
            if best.is_none_or(|b| pet < b.pet) {
                best = Some(Encroachment {
                    pet,
                    t_ego: e.t,
                    t_other: o.t,
                    point: e.pose.pos(),
                });
            }
        }
    }
    best
}

/// How a user enters a path's corridor, by the angle between its heading and the tangent.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum ConflictKind {
    /// Within [`CROSSING_ANGLE`] of the path direction: it merges in.
    Merging,
    /// Between [`CROSSING_ANGLE`] and [`ONCOMING_ANGLE`]: it crosses.
    Crossing,
    /// Beyond [`ONCOMING_ANGLE`]: it comes head-on into the corridor.
    Oncoming,
}

impl ConflictKind {
    /// The kind of an entry at `angle` (rad) between the user's heading and the tangent.
    pub(crate) fn of_angle(angle: f64) -> Self {
        let a = wrap_angle(angle).abs();
        if a < CROSSING_ANGLE {
            ConflictKind::Merging
        } else if a < ONCOMING_ANGLE {
            ConflictKind::Crossing
        } else {
            ConflictKind::Oncoming
        }
    }
}

/// Where and when a track enters a path's corridor.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct PathEntry {
    /// Time of the first sample inside the corridor, s.
    pub t: f64,
    /// Arc length on the path of that sample, m.
    pub s: f64,
    /// Heading minus path tangent there, wrapped to (−π, π], rad.
    pub angle: f64,
    /// How it enters.
    pub kind: ConflictKind,
}

/// The first entry of `track` into the corridor of half-width `half_width` (m) around
/// `path` between arc lengths `s_lo` and `s_hi`; `None` when the track starts inside the
/// corridor (a leader or follower, not an entry), never enters it, or is empty.
pub fn path_entry(
    path: &Path,
    s_lo: f64,
    s_hi: f64,
    track: &[TimedPose],
    half_width: f64,
) -> Option<PathEntry> {
    let inside = |p: &TimedPose| {
        let (s, lat) = path.project_near(p.pose.pos(), s_lo, s_hi);
        (s >= s_lo && s <= s_hi && lat.abs() < half_width).then_some(s)
    };
    let first = track.first()?;
    if inside(first).is_some() {
        return None;
    }
    track.iter().find_map(|p| {
        inside(p).map(|s| {
            let angle = wrap_angle(p.pose.heading - path.heading_at(s));
            PathEntry {
                t: p.t,
                s,
                angle,
                kind: ConflictKind::of_angle(angle),
            }
        })
    })
}

#[cfg(test)]
mod tests {
    use super::*;

    fn track(t0: f64, from: (f64, f64), v: (f64, f64), n: usize) -> Vec<TimedPose> {
        (0..n)
            .map(|k| {
                let t = t0 + 0.1 * k as f64;
                TimedPose {
                    t,
                    pose: Pose::new(from.0 + v.0 * t, from.1 + v.1 * t, v.1.atan2(v.0)),
                }
            })
            .collect()
    }

    #[test]
    fn crossing_pedestrian_pet_by_hand() {
        // Ego along x at 10 m/s; a pedestrian crossing x = 20 at 1.5 m/s from y = −4.5.
        // The ego is at x = 20 at t = 2.0 s, the pedestrian at y = 0 at t = 3.0 s.
        let ego = track(0.0, (0.0, 0.0), (10.0, 0.0), 41);
        let ped = track(0.0, (20.0, -4.5), (0.0, 1.5), 41);
        // Radius 0.1 m: only the samples at exactly that place overlap.
        let e = post_encroachment_time(&ego, &ped, 0.1).expect("paths cross");
        assert!((e.pet - 1.0).abs() < 1e-9, "{e:?}");
        assert!(e.t_other >= e.t_ego, "the ego reached the place first");
        // Wider bodies meet sooner: at radius 2 m the ego at x = 21 (2.1 s) already
        // overlaps the pedestrian at y = −1.65 (1.9 s).
        let wide = post_encroachment_time(&ego, &ped, 2.0).unwrap();
        assert!(wide.pet < e.pet);
        // Moving apart: never within reach.
        let away = track(0.0, (20.0, -4.5), (0.0, -1.5), 41);
        assert_eq!(post_encroachment_time(&ego, &away, 2.0), None);
    }

    #[test]
    fn entry_kinds() {
        let path = Path::new(&[V2::new(0.0, 0.0), V2::new(100.0, 0.0)]);
        let crossing = track(0.0, (30.0, -6.0), (0.0, 2.0), 41);
        let e = path_entry(&path, 0.0, 60.0, &crossing, 2.0).expect("enters");
        assert_eq!(e.kind, ConflictKind::Crossing);
        // y = −6 + 2t < −2 until t = 2 s; the first sample inside is t = 2.1 s (−1.8).
        assert!(
            (e.t - 2.1).abs() < 1e-9 && (e.s - 30.0).abs() < 1e-9,
            "{e:?}"
        );
        let merging = track(0.0, (10.0, -3.5), (8.0, 1.0), 41);
        assert_eq!(
            path_entry(&path, 0.0, 60.0, &merging, 2.0).map(|e| e.kind),
            Some(ConflictKind::Merging)
        );
        let leader = track(0.0, (20.0, 0.0), (8.0, 0.0), 41);
        assert_eq!(path_entry(&path, 0.0, 60.0, &leader, 2.0), None);
        // Entering beyond the window does not count.
        let late = track(0.0, (80.0, -6.0), (0.0, 2.0), 41);
        assert_eq!(path_entry(&path, 0.0, 60.0, &late, 2.0), None);
        assert_eq!(ConflictKind::of_angle(3.0), ConflictKind::Oncoming);
    }
}
