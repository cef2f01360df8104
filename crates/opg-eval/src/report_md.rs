//! `report.md`: the report as a document, its tables shaped like the paper's (Table I object
//! query SR by type, the SPL table with one column per target object, the ablation table with
//! NSR and SPL), each with the paper's own figures beside ours, then the other measurements and
//! the full text report. Pictures written by the same run are linked.

use super::EvalReport;
use super::e2_objnav::map_file;
use crate::figure::f3 as fo;
use std::fmt::Write;

fn f3(x: f64) -> String {
    if x.is_finite() {
        format!("{x:.3}")
    } else {
        "–".into()
    }
}

/// Under a table: each scene's `null` figures with their reasons, and each mean that covers
/// fewer than all scenes.
fn null_notes<'a>(
    s: &mut String,
    per_scene: impl Iterator<Item = (&'a String, &'a crate::figure::NullReasons)>,
    covers: &std::collections::BTreeMap<String, crate::figure::Covered>,
) {
    for (name, reasons) in per_scene {
        for (figure, why) in reasons {
            let _ = writeln!(s, "\n`{name}`: {figure} is null ({why}).");
        }
    }
    for (figure, c) in covers {
        if c.scenes != c.of {
            let _ = writeln!(s, "\nThe {figure} mean covers {}.", c.coverage_note());
        }
    }
}

/// The report as Markdown (module docs).
pub fn markdown(r: &EvalReport) -> String {
    let mut s = String::new();
    let _ = writeln!(s, "# opg evaluation\n");
    let _ = writeln!(
        s,
        "Seed {}, scene set *{}*, sensor condition *{}* (evaluation.md's noise model), servo *{}* (E2, E5, E6; \
         E4 measures both laws). Scenes: {}.\n",
        r.seed,
        r.set,
        r.condition,
        r.servo,
        r.scenes
            .iter()
            .map(|n| format!("`{n}`"))
            .collect::<Vec<_>>()
            .join(", ")
    );
    let _ = writeln!(s, "Experiments run: {}.", r.ran.join(", "));
    if !r.pending.is_empty() {
        let _ = writeln!(
            s,
            "Not run (not implemented in this build): {}.",
            r.pending
                .iter()
                .map(|p| p.key.as_str())
                .collect::<Vec<_>>()
                .join(", ")
        );
    }
    summary(&mut s, r);
    if let Some(e) = &r.e1 {
        let _ = writeln!(
            s,
            "\n## Object query (E1) — the paper's Table I\n\nSuccess rate of the first result, {} queries generated from the ground truth with synonyms and paraphrases. Text encoder: {}.\n",
            e.queries, e.text_encoder
        );
        let _ = writeln!(
            s,
            "| method / scene | Object | Relation | Room+Relation | Avg. |"
        );
        let _ = writeln!(s, "|---|---|---|---|---|");
        for (m, v) in [
            ("ConceptGraphs (paper)", [0.58, 0.63, 0.60, 0.60]),
            ("VLMaps (paper)", [0.60, 0.70, 0.75, 0.68]),
            ("HOV-SG (paper)", [0.63, 0.75, 0.85, 0.74]),
            ("object–path graph (paper)", [0.68, 0.88, 0.93, 0.83]),
        ] {
            let _ = writeln!(
                s,
                "| {m} | {:.2} | {:.2} | {:.2} | {:.2} |",
                v[0], v[1], v[2], v[3]
            );
        }
        for (name, q) in &e.per_scene {
            let _ = writeln!(
                s,
                "| opg: `{name}` | {} | {} | {} | {} |",
                f3(q.object),
                f3(q.relation),
                f3(q.room_relation),
                f3(q.avg)
            );
        }
        let _ = writeln!(
            s,
            "| **opg, mean** | **{}** | **{}** | **{}** | **{}** |",
            f3(e.object),
            f3(e.relation),
            f3(e.room_relation),
            f3(e.avg)
        );
        let p = &e.paper_object_only;
        let _ = writeln!(
            s,
            "\nThe table's *Object* column asks only for categories unique in the scene, of objects the map found. **The paper's object-only protocol** asks \"the <category>\" once per ground-truth object — every category, repeated ones included, unmapped targets counted as failures — {} queries, {} of their targets never mapped:\n\n| scene | instance success | category success | queries | repeated category | unmapped |\n|---|---|---|---|---|---|",
            p.queries, p.unmapped_targets
        );
        for (name, x) in &p.per_scene {
            let _ = writeln!(
                s,
                "| `{name}` | {} | {} | {} | {} | {} |",
                fo(x.instance_success),
                fo(x.category_success),
                x.queries,
                x.repeated_category,
                x.unmapped_targets
            );
        }
        let _ = writeln!(
            s,
            "| **mean** ({} of {} scenes) | **{}** | **{}** | {} | | {} |",
            p.covers.scenes,
            p.covers.of,
            fo(p.instance_success),
            fo(p.category_success),
            p.queries,
            p.unmapped_targets
        );
    }
    if let Some(e) = &r.e2 {
        let _ = writeln!(
            s,
            "\n## Object navigation (E2) — the paper's SPL table\n\nSPL per target object over 10 start points (localise → route → servo → final approach; success: stopped within 1.0 m of the object). {} episodes. \"at node\": the same drives had the robot stopped at the goal node, the paper's behaviour.\n",
            e.episodes
        );
        let _ = writeln!(
            s,
            "| method / scene | Obj-1 | Obj-2 | Obj-3 | Obj-4 | Obj-5 | Avg. SPL | success | SPL at node |"
        );
        let _ = writeln!(s, "|---|---|---|---|---|---|---|---|---|");
        for (m, v) in [
            ("VLMaps (paper)", [0.21, 0.26, 0.18, 0.29, 0.23, 0.234]),
            ("HOV-SG (paper)", [0.34, 0.38, 0.31, 0.46, 0.36, 0.37]),
            (
                "object–path graph (paper)",
                [0.40, 0.43, 0.38, 0.41, 0.42, 0.408],
            ),
        ] {
            let _ = writeln!(
                s,
                "| {m} | {:.2} | {:.2} | {:.2} | {:.2} | {:.2} | {:.3} | | |",
                v[0], v[1], v[2], v[3], v[4], v[5]
            );
        }
        for (name, x) in &e.per_scene {
            let mut cols: Vec<String> = x.spl_by_target.iter().map(|v| f3(*v)).collect();
            cols.resize(5, "–".into());
            let _ = writeln!(
                s,
                "| opg: `{name}` | {} | {} | {} | {} |",
                cols.join(" | "),
                f3(x.spl),
                f3(x.success),
                f3(x.spl_at_node)
            );
        }
        let _ = writeln!(
            s,
            "| **opg, mean** | | | | | | **{}** | {} | {} |",
            f3(e.spl),
            f3(e.success),
            f3(e.spl_at_node)
        );
        let _ = writeln!(
            s,
            "\nThe paper's protocol is the *SPL at node* column: the robot stops at the retrieved graph node (success {}, SPL {}); ours adds the final approach (success {}, SPL {}). Failed episodes by the first stage that failed:\n\n| no match | wrong object | not localised | no route | lost on an edge | stopped too far |\n|---|---|---|---|---|---|\n| {} |",
            f3(e.success_at_node),
            f3(e.spl_at_node),
            f3(e.success),
            f3(e.spl),
            super::e2_objnav::FAILURE_STAGES
                .iter()
                .map(|k| e.failure_stages.get(*k).copied().unwrap_or(0).to_string())
                .collect::<Vec<_>>()
                .join(" | ")
        );
        let _ = writeln!(s);
        for name in e.per_scene.keys() {
            let _ = writeln!(s, "- `{name}`: [{f}]({f})", f = map_file(name));
        }
    }
    if let Some(e) = &r.e3 {
        let _ = writeln!(
            s,
            "\n## Node retrieval (E3)\n\nPanoramic observation within 0.5 m of a node, random heading; {} queries. Paper: R@1 0.72–0.88, R@5 0.92–0.97. R@1/3/5 use the structure channel (objects + the walls around the node, every node indexed) and structure verification (the scan aligned to the map around the candidates); *without scan matching* is the structure channel without that verification; *without structure* ranks the same observations by their objects alone.\n",
            e.queries
        );
        let _ = writeln!(
            s,
            "| scene | R@1 | R@3 | R@5 | R@1 descriptor only | R@1 / R@5 without scan matching | R@1 / R@5 without structure | R@1 descriptor only without structure | indexed (without structure) / nodes | queries |\n|---|---|---|---|---|---|---|---|---|---|"
        );
        for (name, x) in &e.per_scene {
            let _ = writeln!(
                s,
                "| `{name}` | {} | {} | {} | {} | {} / {} | {} / {} | {} | {} ({}) / {} | {} |",
                fo(x.r1),
                fo(x.r3),
                fo(x.r5),
                fo(x.descriptor_only.r1),
                fo(x.without_scan_match.r1),
                fo(x.without_scan_match.r5),
                fo(x.without_structure.r1),
                fo(x.without_structure.r5),
                fo(x.descriptor_only_without_structure.r1),
                x.nodes_indexed,
                x.nodes_indexed_without_structure,
                x.nodes,
                x.queries
            );
        }
        let _ =
            writeln!(
                s,
                "| **mean**{} | **{}** | **{}** | **{}** | {} | {} / {} | {} / {} | {} | | {} |",
                e.covers.get("r1").filter(|c| c.scenes != c.of).map_or_else(
                    String::new,
                    |c| format!(" ({} of {} scenes)", c.scenes, c.of)
                ),
                fo(e.r1),
                fo(e.r3),
                fo(e.r5),
                fo(e.descriptor_only.r1),
                fo(e.without_scan_match.r1),
                fo(e.without_scan_match.r5),
                fo(e.without_structure.r1),
                fo(e.without_structure.r5),
                fo(e.descriptor_only_without_structure.r1),
                e.queries
            );
        if !e.by_truth_objects.is_empty() {
            let _ = writeln!(
                s,
                "\nBy the truth node's object count (pooled over scenes):\n\n| objects at the truth node | queries | R@1 / R@5 | R@1 / R@5 without structure |\n|---|---|---|---|"
            );
            for (bucket, b) in &e.by_truth_objects {
                let _ = writeln!(
                    s,
                    "| {bucket} | {} | {} / {} | {} / {} |",
                    b.queries,
                    fo(b.r1),
                    fo(b.r5),
                    fo(b.r1_without_structure),
                    fo(b.r5_without_structure)
                );
            }
        }
        if !e.structure_weight_sweep.is_empty() {
            let _ = writeln!(
                s,
                "\nThe structure channel's weight w (the joint score is (1 − w)·objects + w·walls; sweep queries, pooled): {}.",
                e.structure_weight_sweep
                    .iter()
                    .map(|p| format!("w = {:.2}: R@1 {} / R@5 {}", p.weight, fo(p.r1), fo(p.r5)))
                    .collect::<Vec<_>>()
                    .join("; ")
            );
        }
        null_notes(
            &mut s,
            e.per_scene.iter().map(|(n, x)| (n, &x.null_reasons)),
            &e.covers,
        );
    }
    if let Some(e) = &r.e4 {
        use super::e4_servo::{FOVS_DEG, SNAPSHOT_SIZES, law_name, size_key};
        let _ = writeln!(
            s,
            "\n## Edge navigation (E4)\n\nMedian translation error ‖p_r − p_n‖ (m) versus snapshot size and field of view; {} episodes, each run under both servo laws from the same start with the same seed: *range-aided (ours)* is the top-level `median_error_m`, *bearing-only (paper's law)* is `bearing_only`. The paper shows this as a plot (its navigation-error figure), with no numbers to set beside ours.\n\n![E4 error plot]({})\n",
            e.episodes,
            super::e4_servo::PLOT_FILE
        );
        let _ = writeln!(
            s,
            "| FOV | law | {} |",
            SNAPSHOT_SIZES
                .iter()
                .map(|k| size_key(*k))
                .collect::<Vec<_>>()
                .join(" | ")
        );
        let _ = writeln!(s, "|---|---|{}", "---|".repeat(SNAPSHOT_SIZES.len()));
        for fov in FOVS_DEG {
            for law in opg_servo::ServoMode::ALL {
                let m = e.law(law).median_error_m.get(&fov.to_string());
                let _ = writeln!(
                    s,
                    "| {fov}° | {} | {} |",
                    law_name(law),
                    SNAPSHOT_SIZES
                        .iter()
                        .map(|k| fo(m.and_then(|m| m.get(&size_key(*k))).copied().flatten()))
                        .collect::<Vec<_>>()
                        .join(" | ")
                );
            }
        }
        for (name, why) in &e.scenes_without_goals {
            let _ = writeln!(s, "\n`{name}`: no goal, no E4 run ({why}).");
        }
        if e.covers.scenes != e.covers.of {
            let _ = writeln!(
                s,
                "\nThe figures pool the pairs of {}.",
                e.covers.coverage_note()
            );
        }
        if e.range_aided
            .cells
            .values()
            .flat_map(|c| c.values())
            .any(|c| c.runs == 0)
        {
            let _ = writeln!(s, "\nA cell with no run is null (—).");
        }
    }
    if let Some(e5) = &r.e5 {
        let _ = writeln!(
            s,
            "\n## Route navigation (E5)\n\nNSR: node transitions ending within 0.3 m of the node; PLR: driven / graph path length. Paper: NSR 0.91, PLR 1.23 (its bearing-only law, stopping at every node). Both laws drive the same routes with the same seeds.\n"
        );
        for (law, e) in e5.laws() {
            let name = match law {
                opg_servo::ServoMode::RangeAided => "Range-aided executor (ours)",
                opg_servo::ServoMode::BearingOnly => "Bearing-only law (the paper's)",
            };
            let _ = writeln!(
                s,
                "**{name}**\n\n| scene | transitions | NSR | PLR | NSR, stop at every node | PLR, stop at every node |\n|---|---|---|---|---|---|"
            );
            for (name, x) in &e.per_scene {
                let _ = writeln!(
                    s,
                    "| `{name}` | {} | {} | {} | {} | {} |",
                    x.pass_through.transitions,
                    f3(x.pass_through.nsr),
                    f3(x.pass_through.plr),
                    f3(x.stop_at_every_node.nsr),
                    f3(x.stop_at_every_node.plr)
                );
            }
            let _ = writeln!(
                s,
                "| **mean** | {} | **{}** | **{}** | {} | {} |",
                e.transitions,
                f3(e.nsr),
                f3(e.plr),
                f3(e.stop_at_every_node.nsr),
                f3(e.stop_at_every_node.plr)
            );
            null_notes(
                &mut s,
                e.per_scene.iter().map(|(n, x)| (n, &x.null_reasons)),
                &e.covers,
            );
            s.push('\n');
        }
    }
    if let Some(e6) = &r.e6 {
        let _ = writeln!(
            s,
            "\n## Ablations (E6) — the paper's ablation table\n\nE2's episodes with one part removed; NSR over their node transitions. A *query switch* keeps the graph and makes the retrieval ignore a level; a *graph* ablation removes the part from the object scene graph and queries what is left. The paper's figures (its bearing-only law) in brackets beside that law's rows.\n"
        );
        let paper = |v: crate::e2_objnav::Variant| {
            use crate::e2_objnav::Variant as V;
            match v {
                V::Full => ("0.88", "0.42"),
                V::WithoutRoom | V::GraphWithoutRooms => ("0.83", "0.38"),
                V::WithoutSupporter | V::GraphWithoutSupporters => ("0.77", "0.32"),
                V::WithoutRelation | V::GraphWithoutRelations => ("0.81", "0.36"),
                V::WithoutWeighting => ("0.82", "0.36"),
            }
        };
        for (law, t) in e6.laws() {
            let name = match law {
                opg_servo::ServoMode::RangeAided => "Range-aided executor (ours)",
                opg_servo::ServoMode::BearingOnly => "Bearing-only law (the paper's)",
            };
            let _ = writeln!(
                s,
                "**{name}**\n\n| variant | what is removed | NSR | SPL | success | wrong object |\n|---|---|---|---|---|---|"
            );
            for (v, a) in t.rows() {
                // The paper's figures are its bearing-only law's: beside that law's rows only.
                let (pn, ps) = match law {
                    opg_servo::ServoMode::BearingOnly => {
                        let (n, p) = paper(v);
                        (format!(" ({n})"), format!(" ({p})"))
                    }
                    opg_servo::ServoMode::RangeAided => (String::new(), String::new()),
                };
                let _ = writeln!(
                    s,
                    "| `{}` | {} | {}{pn} | {}{ps} | {} | {} |",
                    v.key(),
                    crate::e6_ablation::variant_note(v),
                    fo(a.nsr),
                    fo(a.spl),
                    fo(a.success),
                    a.wrong_object
                );
            }
            let c = &t.full.covers["spl"];
            if c.scenes < c.of {
                let _ = writeln!(
                    s,
                    "\nMeans over the scenes with episodes: {}.",
                    c.coverage_note()
                );
            }
            s.push('\n');
        }
    }
    if let Some(m) = &r.mapping {
        let _ = writeln!(
            s,
            "\n## Fused objects (mapping)\n\nAgainst ground truth: category and centroid within 0.5 m, one-to-one. Targets: precision and recall ≥ 0.90.\n\n| scene | precision | recall | over-segmented | under-segmented |\n|---|---|---|---|---|"
        );
        for (name, x) in &m.per_scene {
            let _ = writeln!(
                s,
                "| `{name}` | {} | {} | {} | {} |",
                fo(x.precision),
                fo(x.recall),
                fo(x.over_segmented),
                fo(x.under_segmented)
            );
        }
        let _ = writeln!(
            s,
            "| **mean** | **{}** | **{}** | {} | {} |",
            fo(m.precision),
            fo(m.recall),
            fo(m.over_segmented),
            fo(m.under_segmented)
        );
        null_notes(
            &mut s,
            m.per_scene.iter().map(|(n, x)| (n, &x.null_reasons)),
            &m.covers,
        );
    }
    if let Some(g) = &r.scene_graph {
        let _ = writeln!(
            s,
            "\n## Scene graph\n\nPooled over scenes. HOV-SG reports room precision / recall 84.1 / 83.6 on HM3DSem.\n\n| room precision | room recall | doorway recall | room label accuracy | supporter accuracy | relation accuracy |\n|---|---|---|---|---|---|\n| {} | {} | {} | {} | {} | {} |",
            fo(g.room_precision),
            fo(g.room_recall),
            fo(g.doorway_recall),
            fo(g.room_label_accuracy),
            fo(g.supporter_accuracy),
            fo(g.relation_accuracy)
        );
        for (figure, why) in &g.null_reasons {
            let _ = writeln!(s, "\n{figure} is null: {why} in every scene.");
        }
    }
    if let Some(g) = &r.path_graph {
        let _ = writeln!(
            s,
            "\n## Path graph\n\n| scene | nodes | edges | connected fraction | coverage | path ratio |\n|---|---|---|---|---|---|"
        );
        for (name, x) in &g.per_scene {
            let _ = writeln!(
                s,
                "| `{name}` | {} | {} | {} | {} | {} |",
                x.nodes,
                x.edges,
                fo(x.connected_fraction),
                fo(x.coverage),
                fo(x.path_ratio)
            );
        }
        let _ = writeln!(
            s,
            "| **mean** | | | {} | {} | {} |",
            fo(g.connected_fraction),
            fo(g.coverage),
            fo(g.path_ratio)
        );
        null_notes(
            &mut s,
            g.per_scene.iter().map(|(n, x)| (n, &x.null_reasons)),
            &g.covers,
        );
    }
    let _ = writeln!(
        s,
        "\n## Full text report\n\nEvery table of `opg eval`, with the failure breakdowns.\n\n```\n{}```",
        r.to_text()
    );
    s
}

/// The headline table: each experiment's figure against its target and the paper's.
fn summary(s: &mut String, r: &EvalReport) {
    let mut rows: Vec<[String; 4]> = Vec::new();
    if let Some(m) = &r.mapping {
        rows.push([
            "fused objects: precision / recall".into(),
            format!("{} / {}", fo(m.precision), fo(m.recall)),
            "≥ 0.90 / ≥ 0.90".into(),
            "–".into(),
        ]);
    }
    if let Some(e) = &r.e1 {
        rows.push([
            "E1 object query SR (avg)".into(),
            f3(e.avg),
            "≥ 0.90".into(),
            "0.83 (HOV-SG 0.74)".into(),
        ]);
    }
    if let Some(e) = &r.e2 {
        rows.push([
            "E2 object navigation SPL".into(),
            format!("{} (at node {})", f3(e.spl), f3(e.spl_at_node)),
            "–".into(),
            "0.408 (HOV-SG 0.37)".into(),
        ]);
    }
    if let Some(e) = &r.e3 {
        rows.push([
            "E3 node retrieval R@1 / R@5".into(),
            format!(
                "{} / {} (without structure {} / {})",
                fo(e.r1),
                fo(e.r5),
                fo(e.without_structure.r1),
                fo(e.without_structure.r5)
            ),
            "–".into(),
            "0.72–0.88 / 0.92–0.97".into(),
        ]);
    }
    if let Some(e) = &r.e5 {
        rows.push([
            "E5 route navigation NSR / PLR, range-aided (ours)".into(),
            format!("{} / {}", f3(e.range_aided.nsr), f3(e.range_aided.plr)),
            "≥ 0.97 / ≤ 1.10".into(),
            "–".into(),
        ]);
        rows.push([
            "E5 route navigation NSR / PLR, bearing-only (the paper's law), stop at every node"
                .into(),
            format!(
                "{} / {}",
                f3(e.bearing_only.stop_at_every_node.nsr),
                f3(e.bearing_only.stop_at_every_node.plr)
            ),
            "–".into(),
            "0.91 / 1.23".into(),
        ]);
    }
    if let Some(e) = &r.e6 {
        rows.push([
            "E6 full system NSR / SPL, range-aided (ours)".into(),
            format!(
                "{} / {}",
                fo(e.range_aided.full.nsr),
                fo(e.range_aided.full.spl)
            ),
            "–".into(),
            "–".into(),
        ]);
        rows.push([
            "E6 full system NSR / SPL, bearing-only (the paper's law)".into(),
            format!(
                "{} / {}",
                fo(e.bearing_only.full.nsr),
                fo(e.bearing_only.full.spl)
            ),
            "–".into(),
            "0.88 / 0.42".into(),
        ]);
    }
    if rows.is_empty() {
        return;
    }
    let _ = writeln!(
        s,
        "\n## Summary\n\n| measurement | opg | target | paper |\n|---|---|---|---|"
    );
    for [a, b, c, d] in rows {
        let _ = writeln!(s, "| {a} | {b} | {c} | {d} |");
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn an_empty_report_still_names_its_scenes_and_has_no_tables() {
        let r = EvalReport {
            seed: 3,
            set: "files".into(),
            condition: "standard".into(),
            servo: opg_servo::ServoMode::RangeAided,
            scenes: vec!["fixture:apartment".into()],
            ran: vec![],
            pending: vec![],
            mapping: None,
            scene_graph: None,
            path_graph: None,
            e1: None,
            e2: None,
            e3: None,
            e4: None,
            e5: None,
            e6: None,
        };
        let md = markdown(&r);
        assert!(md.starts_with("# opg evaluation"));
        assert!(md.contains("Seed 3") && md.contains("`fixture:apartment`"));
        assert!(!md.contains("## Summary") && !md.contains("Table I"));
    }

    #[test]
    fn e3_and_e4_tables_show_null_figures_as_a_dash_and_name_both_laws() {
        use crate::e3_retrieval::{Recalls, RetrievalReport, RetrievalScore};
        use crate::e4_servo::{E4Law, E4Report};
        use crate::figure::Covered;
        use std::collections::BTreeMap;
        let none = Recalls {
            r1: None,
            r3: None,
            r5: None,
        };
        let empty = RetrievalScore {
            r1: None,
            r3: None,
            r5: None,
            queries: 0,
            heading_error_deg_median: None,
            heading_error_deg_mean: None,
            mean_detections: None,
            nodes: 0,
            nodes_indexed: 0,
            descriptor_only: none,
            without_structure: none,
            without_scan_match: none,
            descriptor_only_without_structure: none,
            nodes_indexed_without_structure: 0,
            null_reasons: BTreeMap::from([("r1".to_owned(), "the graph has no nodes".to_owned())]),
        };
        let law = E4Law {
            median_error_m: BTreeMap::new(),
            cells: BTreeMap::new(),
            null_reasons: BTreeMap::new(),
        };
        let r = EvalReport {
            seed: 0,
            set: "files".into(),
            condition: "standard".into(),
            servo: opg_servo::ServoMode::RangeAided,
            scenes: vec!["bare".into()],
            ran: vec!["E3".into(), "E4".into()],
            pending: vec![],
            mapping: None,
            scene_graph: None,
            path_graph: None,
            e1: None,
            e2: None,
            e3: Some(RetrievalReport {
                r1: None,
                r3: None,
                r5: None,
                queries: 0,
                heading_error_deg_median: None,
                descriptor_only: none,
                without_structure: none,
                without_scan_match: none,
                descriptor_only_without_structure: none,
                by_truth_objects: BTreeMap::new(),
                structure_weight_sweep: vec![],
                covers: BTreeMap::from([("r1".to_owned(), Covered::over([None]))]),
                per_scene: BTreeMap::from([("bare".to_owned(), empty)]),
                sweep: vec![],
            }),
            e4: Some(E4Report {
                range_aided: law.clone(),
                bearing_only: law,
                episodes: 0,
                goals_per_scene: BTreeMap::from([("bare".to_owned(), 0)]),
                scenes_without_goals: BTreeMap::from([(
                    "bare".to_owned(),
                    "the graph has no nodes".to_owned(),
                )]),
                covers: Covered::over([None]),
                median_start_m: None,
            }),
            e5: None,
            e6: None,
        };
        let md = markdown(&r);
        assert!(
            md.contains("| `bare` | — | — | — | — | — / — | — / — | — | 0 (0) / 0 | 0 |"),
            "{md}"
        );
        assert!(
            md.contains("`bare`: r1 is null (the graph has no nodes)."),
            "{md}"
        );
        assert!(md.contains("The r1 mean covers 0 of 1 scenes."), "{md}");
        assert!(
            md.contains("| 90° | range-aided (ours) | — | — | — | — | — | — |"),
            "{md}"
        );
        assert!(
            md.contains("| 90° | bearing-only (paper's law) | — |"),
            "{md}"
        );
        assert!(
            md.contains("`bare`: no goal, no E4 run (the graph has no nodes)."),
            "{md}"
        );
        assert!(!md.contains("NaN"), "{md}");
        assert_tables_well_formed(&md);
    }

    /// Every table's delimiter row has as many cells as its header (a Markdown renderer shows
    /// a table whose two differ as text).
    fn assert_tables_well_formed(md: &str) {
        let lines: Vec<&str> = md.lines().collect();
        let cells = |l: &str| l.trim().trim_matches('|').split('|').count();
        let mut tables = 0;
        for (i, l) in lines.iter().enumerate().skip(1) {
            if l.starts_with("|---") {
                tables += 1;
                assert_eq!(
                    cells(lines[i - 1]),
                    cells(l),
                    "header {:?} vs delimiter {l:?}",
                    lines[i - 1]
                );
            }
        }
        assert!(tables > 0, "{md}");
    }

    #[test]
    fn non_finite_figures_print_as_a_dash() {
        assert_eq!(f3(f64::NAN), "–");
        assert_eq!(f3(0.12345), "0.123");
    }
}
