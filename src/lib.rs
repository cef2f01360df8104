//! opg
