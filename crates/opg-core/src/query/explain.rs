//! One-line explanations of query answers, as `opg query` and `opg route --to TEXT` print
//! them (the JSON form is the answer itself).

use super::{NoMatch, QueryMatch};

impl NoMatch {
    /// "; nearest: a (object 3, 0.52), b (object 7, 0.40)": the candidates of a no-match
    /// answer, for a one-line message (empty when there are none).
    pub fn nearest_text(&self) -> String {
        let nm = self;
        if nm.nearest.is_empty() {
            return String::new();
        }
        let list: Vec<String> = nm
            .nearest
            .iter()
            .map(|c| format!("{} (object {}, {:.2})", c.label, c.object, c.similarity))
            .collect();
        format!("; nearest: {}", list.join(", "))
    }
}

impl QueryMatch {
    /// One line on why this match scored what it did (target similarity and its signals, the
    /// room, the supporter or anchor), as `opg query` prints it.
    pub fn explain_line(&self) -> String {
        let m = self;
        let e = &m.explanation;
        let mut parts = vec![format!("target {:.2}", e.target.similarity)];
        let sig: Vec<String> = [
            ("feature", e.target.feature),
            ("label", e.target.label),
            ("caption", e.target.caption),
        ]
        .iter()
        .filter_map(|(n, v)| v.map(|v| format!("{n} {v:.2}")))
        .collect();
        parts[0].push_str(&format!(" ({})", sig.join(", ")));
        if let Some(r) = &e.room {
            parts.push(format!(
                "room {} {:?} {:.2}{} ({:+.2})",
                r.room.map_or("-".to_string(), |r| r.to_string()),
                r.label,
                r.similarity,
                if r.best { ", best" } else { "" },
                r.term
            ));
        }
        if let Some(s) = &e.supporter {
            match s.object {
                Some(o) => parts.push(format!(
                    "{} object {} ({}) {:.2} via {}{} ({:+.2})",
                    s.relation.map_or("related to", |r| r.phrase()),
                    o,
                    s.label,
                    s.similarity,
                    s.evidence.name(),
                    if s.holds && s.anchor_matches {
                        ", holds"
                    } else {
                        ", does not hold"
                    },
                    s.term
                )),
                None => parts.push(format!("no anchor related ({:+.2})", s.term)),
            }
        }
        parts.join(" · ")
    }
}
