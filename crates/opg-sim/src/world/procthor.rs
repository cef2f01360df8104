//! Import of ProcTHOR houses into the scene format.
