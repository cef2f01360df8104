//! The evaluation sets (issue 18, item 1): `standard` is today's 7 scenes, `realistic` the 8
//! realistic floor plans and all five ProcTHOR houses, `all` both with each scene once.

use opg_eval::scene_set;

#[test]
fn the_sets_hold_their_scenes_once_each() {
    let names = |set: &str| -> Vec<String> {
        scene_set(set)
            .unwrap()
            .into_iter()
            .map(|(n, s)| {
                s.validate().unwrap_or_else(|e| panic!("{set}: {n}: {e}"));
                n
            })
            .collect()
    };
    let standard = names("standard");
    assert_eq!(standard.len(), 7, "{standard:?}");
    assert_eq!(names(""), standard, "empty is standard");
    let realistic = names("realistic");
    assert_eq!(
        realistic
            .iter()
            .filter(|n| n.starts_with("realistic:"))
            .count(),
        8,
        "{realistic:?}"
    );
    assert_eq!(
        realistic
            .iter()
            .filter(|n| n.starts_with("procthor:"))
            .count(),
        5,
        "{realistic:?}"
    );
    let all = names("all");
    // procthor_746 is in both sets: once in `all`.
    assert_eq!(all.len(), 7 + 13 - 1, "{all:?}");
    let unique: std::collections::BTreeSet<&String> = all.iter().collect();
    assert_eq!(unique.len(), all.len(), "a scene twice in `all`");
    let err = scene_set("hard").unwrap_err().to_string();
    assert!(
        err.contains("\"hard\"") && err.contains("realistic"),
        "{err}"
    );
}
