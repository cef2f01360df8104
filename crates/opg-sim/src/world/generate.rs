//! Procedural apartments (evaluation.md, "Worlds").
