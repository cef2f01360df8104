//! # opg-retrieve
//!
//! Node localisation on the object–path graph (paper §III-D.2, design.md §4.4): semantic
//! panoramic descriptors with `N` angular bins, rotation-invariant matching over circular
//! shifts with a shift-invariant prefilter, and top-K node retrieval with the heading offset of
//! the best shift.
//!
//! The descriptors and the matcher arrive with the localisation issue; this crate is the place
//! the workspace reserves for them, and it depends only on `opg-core`.
#![deny(missing_docs)]
