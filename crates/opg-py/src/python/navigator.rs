//! `opg.Navigator`: the servo navigator (`opg_servo::navigator`, paper §III-D) on a graph:
//! localise, route and drive node to node, one pure `step` per observation.

use super::convert::{config_from, to_python};
use super::errors::{Error, OrRaise, input};
use super::graph::{Graph, id_of, observation_from};
use opg::retrieve::structure::{StructureRay, StructureScan};
use opg::servo::{Navigator as Inner, NavigatorConfig};
use opg_core::route::Goal;
use opg_core::{NavNodeId, ObjectId};
use pyo3::prelude::*;
use std::sync::Arc;

pub(super) fn register(m: &Bound<'_, PyModule>) -> PyResult<()> {
    m.add_class::<Navigator>()?;
    Ok(())
}

/// Drives a robot along the graph by semantic visual servoing (paper §III-D): localises it
/// on the navigation nodes (or starts at a given node), routes to the goal, and servos node to
/// node, re-localising and re-planning when it loses its way — the navigator behind ``opg sim
/// nav`` and ``opg demo``. Each ``step`` is pure: an observation in, a command out.
///
/// Args:
///     graph: the graph (its descriptors and snapshots are prepared here, once).
///     config: navigator settings as a dict (``{"executor": {...}, "max_relocalisations": 4,
///         "localize_top_k": 3}``; unknown keys are an error); default range-aided servoing
///         with unicycle commands.
///
/// Raises:
///     ConfigError: a bad setting (named). InputError: a graph that cannot be navigated.
#[pyclass(module = "opg")]
pub(crate) struct Navigator {
    inner: Inner,
    feature_dim: usize,
    nodes: usize,
    objects: usize,
}

#[pymethods]
impl Navigator {
    #[new]
    #[pyo3(signature = (graph, config=None))]
    fn new(py: Python<'_>, graph: &Graph, config: Option<&Bound<'_, PyAny>>) -> PyResult<Self> {
        let cfg: NavigatorConfig = config_from(config, "navigator config")?;
        let g = Arc::new(graph.graph().clone());
        let feature_dim = g.scene.feature_dim as usize;
        let (nodes, objects) = (g.path.nodes.len(), g.scene.objects.len());
        let inner = py.detach(|| Inner::new(g, cfg)).or_raise()?;
        Ok(Navigator {
            inner,
            feature_dim,
            nodes,
            objects,
        })
    }

    /// Starts the next run at navigation node ``node`` (no start localisation).
    ///
    /// Raises:
    ///     InputError: the node does not exist (named).
    fn start_at(&mut self, node: i64) -> PyResult<()> {
        let node = id_of(node, "nav node", self.nodes)?;
        Ok(self.inner.start_at(NavNodeId(node)).or_raise()?)
    }

    /// Starts the next run by localising on the first observation.
    fn start_unknown(&mut self) {
        self.inner.start_unknown();
    }

    /// Sets the goal to navigation node ``node``; returns it.
    ///
    /// Raises:
    ///     InputError: the node does not exist, or cannot be servoed to (too few usable
    ///     keypoints in its snapshot).
    fn set_goal_node(&mut self, node: i64) -> PyResult<u32> {
        let node = id_of(node, "nav node", self.nodes)?;
        Ok(self
            .inner
            .set_goal(Goal::Node(NavNodeId(node)))
            .or_raise()?
            .0)
    }

    /// Sets the goal to object ``object_id``'s goal node (the closest node that sees it);
    /// returns that node.
    ///
    /// Raises:
    ///     InputError: the object does not exist, or no node sees it (named).
    fn set_goal_object(&mut self, object_id: i64) -> PyResult<u32> {
        let object_id = id_of(object_id, "object", self.objects)?;
        Ok(self
            .inner
            .set_goal(Goal::Object(ObjectId(object_id)))
            .or_raise()?
            .0)
    }

    /// One control step.
    ///
    /// Args:
    ///     observation: what the robot sees now: a dict in the observation format
    ///         (docs/observation-format.md; base-frame bearings; an empty ``keypoints`` list
    ///         when it sees nothing), or its JSON text.
    ///     odom_delta: the motion since the previous step ``(dx, dy, dyaw)`` (m, m, rad, in
    ///         the previous base frame), or None.
    ///     dt: seconds since the previous step.
    ///     scan: a panoramic wall scan of the same moment, or None: a sequence of
    ///         ``(bearing_rad, range_m)`` pairs in the base frame, ``range_m`` None where the
    ///         ray found no wall within reach (a 2D scanner's ranges, or a depth camera turned
    ///         about). It corrects the range-aided pose estimate on the map's walls
    ///         (``config["structure_tracking"]``) and helps (re-)localisation where objects
    ///         are few (``config["structure_localisation"]``); beyond the paper.
    ///
    /// Returns:
    ///     A dict: ``twist`` (``linear_x_m_s``, ``linear_y_m_s``, ``angular_z_rad_s``: unicycle
    ///     or holonomic per ``config["executor"]["drive"]``, ``"Unicycle"`` or
    ///     ``"Holonomic"``), ``state`` (``{"state": "idle" | "localising" | "servoing" |
    ///     "reacquiring" | "arrived" | "gave_up", …}``), ``current_node`` (or None), ``route``
    ///     (node ids), ``target_index``, ``error_rms_rad`` (or None) and ``events`` (a list of
    ///     dicts, each with its ``event``: ``"localised"``, ``"planned"``, ``"passed_relay"``,
    ///     ``"arrived"``, …).
    ///
    /// Raises:
    ///     InputError: an observation that does not parse or has a feature of another
    ///     dimension, a non-finite ``odom_delta`` or ``dt``, a scan ray whose bearing is not
    ///     finite or whose range is not finite and ≥ 0 (named by index).
    #[pyo3(signature = (observation, odom_delta=None, dt=0.1, scan=None))]
    fn step<'py>(
        &mut self,
        py: Python<'py>,
        observation: &Bound<'py, PyAny>,
        odom_delta: Option<(f64, f64, f64)>,
        dt: f64,
        scan: Option<Vec<(f64, Option<f64>)>>,
    ) -> PyResult<Bound<'py, PyAny>> {
        if !dt.is_finite() || dt < 0.0 {
            return Err(input(format!("dt: {dt} is not a finite, non-negative time (s)")).into());
        }
        let odom = odom_delta.map(|(x, y, t)| [x, y, t]);
        if let Some(o) = odom
            && o.iter().any(|v| !v.is_finite())
        {
            return Err(input(format!("odom_delta: {o:?} is not finite")).into());
        }
        let scan = scan.map(scan_from).transpose()?;
        let text = observation_from(py, observation)?;
        let dim = self.feature_dim;
        let inner = &mut self.inner;
        let out = py.detach(|| -> Result<_, Error> {
            let obs = parse(&text, dim)?;
            Ok(inner.step_with_scan(&obs, scan.as_ref(), odom, dt))
        })?;
        to_python(py, &out)
    }

    /// The goal node, or None.
    #[getter]
    fn goal(&self) -> Option<u32> {
        self.inner.goal().map(|n| n.0)
    }

    /// The node the robot is at or last passed, or None.
    #[getter]
    fn current_node(&self) -> Option<u32> {
        self.inner.current_node().map(|n| n.0)
    }

    /// The current route's nodes (the run's targets).
    #[getter]
    fn route(&self) -> Vec<u32> {
        self.inner.targets().iter().map(|n| n.0).collect()
    }

    /// The state, as ``step`` gives it.
    #[getter]
    fn state<'py>(&self, py: Python<'py>) -> PyResult<Bound<'py, PyAny>> {
        to_python(py, &self.inner.state())
    }

    /// Whether the run is over (arrived or gave up).
    #[getter]
    fn done(&self) -> bool {
        self.inner.is_done()
    }

    /// Re-localisations so far in this run.
    #[getter]
    fn relocalisations(&self) -> u32 {
        self.inner.relocalisations()
    }

    /// The configuration, as a dict.
    #[getter]
    fn config<'py>(&self, py: Python<'py>) -> PyResult<Bound<'py, PyAny>> {
        to_python(py, self.inner.config())
    }

    fn __repr__(&self) -> String {
        format!(
            "Navigator(goal={:?}, current_node={:?}, done={})",
            self.inner.goal().map(|n| n.0),
            self.inner.current_node().map(|n| n.0),
            self.inner.is_done()
        )
    }
}

/// An observation's JSON text, parsed and checked (an empty one is allowed: nothing in view).
fn parse(text: &str, dim: usize) -> Result<opg_core::observation::Observation, Error> {
    let obs: opg_core::observation::Observation =
        serde_json::from_str(text).map_err(|e| input(format!("observation: {e}")))?;
    if !obs.keypoints.is_empty() {
        obs.validate(dim)
            .map_err(|e| input(format!("observation: {e}")))?;
    }
    Ok(obs)
}

/// A wall scan from ``(bearing_rad, range_m)`` pairs; the error names the first bad ray.
fn scan_from(rays: Vec<(f64, Option<f64>)>) -> Result<StructureScan, Error> {
    rays.into_iter()
        .enumerate()
        .map(|(i, (bearing_rad, range_m))| {
            if !bearing_rad.is_finite() {
                return Err(input(format!(
                    "scan: ray {i}: bearing_rad {bearing_rad} is not finite"
                )));
            }
            if let Some(r) = range_m
                && !(r.is_finite() && r >= 0.0)
            {
                return Err(input(format!(
                    "scan: ray {i}: range_m {r} is not a finite range ≥ 0 (m; None for no return)"
                )));
            }
            Ok(StructureRay {
                bearing_rad,
                range_m,
            })
        })
        .collect::<Result<Vec<_>, _>>()
        .map(|rays| StructureScan { rays })
}
