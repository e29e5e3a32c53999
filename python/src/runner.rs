//! `gs2pose.DatasetRunner`: `gs2pose run` in this process, over the images
//! a caller hands it, keeping the GPU context, the models and the template
//! banks from call to call (what each `gs2pose-ray` worker holds). Its
//! options are `gs2pose run`'s flags, parsed by the parser the command line
//! uses and built into a run by the same function (`pipeline::RunCommand`,
//! `pipeline::RunArgs::config`), so the two cannot differ.

use std::path::PathBuf;

use pipeline::{
    images_of, Estimator, ImageKey, ImageList, ImageSelection, ModelLibrary, RunCommand, RunConfig,
};
use pyo3::exceptions::PyValueError;
use pyo3::prelude::*;
use pyo3::types::{PyDict, PyList, PyTuple};
use render::GpuContext;

use crate::errors::IntoPyResult;
use crate::posenet::write_stderr;

/// `gs2pose run` over chosen images of a BOP split, in this process.
///
/// Made once, it keeps the GPU context, the loaded models and the template
/// banks, and each ``run`` goes through the images it is given.
#[pyclass(module = "gs2pose", name = "DatasetRunner")]
pub struct PyDatasetRunner {
    dataset: bop::Dataset,
    models: ModelLibrary,
    estimator: Estimator,
    /// The options' run; each call sets its targets, CSV and log.
    config: RunConfig,
    /// Every target the options select.
    targets: Vec<bop::Target>,
}

#[pymethods]
impl PyDatasetRunner {
    /// ``options`` are ``gs2pose run``'s flags as keywords (``crop_side=32``
    /// for ``--crop-side 32``, ``no_depth=True`` for ``--no-depth``, a list
    /// for a comma list), but ``out`` and ``log``, which each ``run`` gets.
    /// ValueError for a bad option, with ``gs2pose run``'s message. With a
    /// Pose-Unet (``coarse="posenet"`` or ``"both"``, ``coarse_model=FILE``)
    /// it writes ``gs2pose run``'s line on the net's training data to
    /// stderr.
    #[new]
    #[pyo3(signature = (dataset, models, **options))]
    fn new(
        py: Python<'_>,
        dataset: PathBuf,
        models: PathBuf,
        options: Option<&Bound<'_, PyDict>>,
    ) -> PyResult<Self> {
        if let Some(name) = ["out", "log"]
            .into_iter()
            .find(|name| options.is_some_and(|o| o.contains(name).unwrap_or(false)))
        {
            return Err(PyValueError::new_err(format!(
                "DatasetRunner: `{name}` is given to run(), not here"
            )));
        }
        let mut args = vec![
            "--dataset".to_owned(),
            path_text(&dataset)?,
            "--models".to_owned(),
            path_text(&models)?,
        ];
        // `gs2pose run` must have --out; a runner is told where each call
        // writes, so its parse gets a stand-in that no call uses.
        args.extend(["--out".to_owned(), "-".to_owned()]);
        args.extend(option_flags(options)?);
        Self::from_command(py, parse(args)?)
    }

    /// A runner from a ``gs2pose run`` command line (without ``run``); its
    /// ``--out`` and ``--log`` are left to each ``run``.
    #[staticmethod]
    fn from_args(py: Python<'_>, args: Vec<String>) -> PyResult<Self> {
        Self::from_command(py, parse(args)?)
    }

    /// Runs the targets of ``images`` (a list of ``(scene_id, im_id)``, each
    /// an image of the options' targets), appending to the results CSV
    /// ``out`` and the log ``log`` as ``gs2pose run --out OUT --log LOG``
    /// does: image by image, synced, skipping images ``out`` already has,
    /// and holding ``out``'s lock while it runs.
    ///
    /// Returns a dict: ``images``, ``images_resumed`` (already in ``out``),
    /// ``instances_ok``, ``instances_failed``, ``failures`` (a list of
    /// ``(scene_id, im_id, obj_id, instance, reason)``) and ``seconds``.
    /// The GIL is released while it runs.
    #[pyo3(signature = (images, out, log=None))]
    fn run<'py>(
        &mut self,
        py: Python<'py>,
        images: Vec<ImageKey>,
        out: PathBuf,
        log: Option<PathBuf>,
    ) -> PyResult<Bound<'py, PyDict>> {
        let select = ImageSelection {
            images: Some(ImageList(images.into_iter().collect())),
            shard: None,
        };
        self.config.targets = select.apply(self.targets.clone()).py()?;
        self.config.out_csv = out;
        self.config.log = log;
        let summary = py
            .detach(|| {
                pipeline::run_dataset(
                    &self.dataset,
                    &mut self.models,
                    &mut self.estimator,
                    &mut self.config,
                    |_| {},
                )
            })
            .py()?;
        let result = PyDict::new(py);
        result.set_item("images", summary.images)?;
        result.set_item("images_resumed", summary.images_resumed)?;
        result.set_item("instances_ok", summary.instances_ok)?;
        result.set_item("instances_failed", summary.instances_failed)?;
        let failures = PyList::empty(py);
        for (key, reason) in &summary.failures {
            failures.append((
                key.scene_id,
                key.im_id,
                key.obj_id,
                key.instance,
                reason.as_str(),
            ))?;
        }
        result.set_item("failures", failures)?;
        result.set_item("seconds", summary.seconds)?;
        Ok(result)
    }

    /// Every image of the options' targets, ``(scene_id, im_id)`` in
    /// scene/image order (the order a run takes them in).
    #[getter]
    fn images(&self) -> Vec<ImageKey> {
        images_of(&self.targets)
    }

    /// The GPU in use.
    #[getter]
    fn adapter(&self) -> String {
        self.estimator.ctx().describe()
    }

    fn __repr__(&self) -> String {
        format!(
            "DatasetRunner({}, {} images, {})",
            self.dataset.root().display(),
            images_of(&self.targets).len(),
            self.estimator.ctx().describe()
        )
    }
}

impl PyDatasetRunner {
    fn from_command(py: Python<'_>, command: RunCommand) -> PyResult<Self> {
        let runner = py.detach(|| {
            let dataset = bop::Dataset::open(&command.run.dataset)?;
            let targets = command.targets(&dataset)?;
            let config = command.run.config(Vec::new())?;
            let estimator = Estimator::new(GpuContext::new()?);
            let models = ModelLibrary::new(&command.run.models, command.run.model_units);
            Ok::<_, pipeline::PipelineError>(Self {
                dataset,
                models,
                estimator,
                config,
                targets,
            })
        })
        .py()?;
        // Once per runner, as `gs2pose run` prints it once per run.
        if let Some(note) = runner.config.init.provenance_note() {
            write_stderr(py, &note);
        }
        Ok(runner)
    }
}

/// What a driver needs of a ``gs2pose run`` command line (without ``run``)
/// before it hands images out, without a GPU: a dict of ``out``, ``log``
/// (or None) and ``images``, the ``(scene_id, im_id)`` of its targets in
/// scene/image order. ValueError for a bad command line, with
/// ``gs2pose run``'s message.
#[pyfunction]
pub fn run_plan(py: Python<'_>, args: Vec<String>) -> PyResult<Bound<'_, PyDict>> {
    let command = parse(args)?;
    let images = py
        .detach(|| {
            let dataset = bop::Dataset::open(&command.run.dataset)?;
            Ok::<_, pipeline::PipelineError>(images_of(&command.targets(&dataset)?))
        })
        .py()?;
    let plan = PyDict::new(py);
    plan.set_item("out", &command.run.out)?;
    plan.set_item("log", &command.run.log)?;
    plan.set_item("images", images)?;
    Ok(plan)
}

/// ``gs2pose run``'s flags for keyword options: ``crop_side=32`` becomes
/// ``--crop-side 32``, ``True`` a bare flag (``False`` and ``None`` none),
/// a list or tuple a comma list.
#[pyfunction]
#[pyo3(signature = (**options))]
pub fn run_flags(options: Option<&Bound<'_, PyDict>>) -> PyResult<Vec<String>> {
    option_flags(options)
}

/// `gs2pose run`'s help, for `gs2pose-ray run --help`.
#[pyfunction]
pub fn run_help() -> String {
    RunCommand::long_help()
}

fn option_flags(options: Option<&Bound<'_, PyDict>>) -> PyResult<Vec<String>> {
    let mut flags = Vec::new();
    for (name, value) in options.into_iter().flat_map(|o| o.iter()) {
        let long = name.extract::<String>()?.replace('_', "-");
        let flag = format!("--{long}");
        if value.is_none() {
            continue;
        }
        if let Ok(on) = value.cast::<pyo3::types::PyBool>() {
            // A switch is there or not; a boolean flag with a value (on by
            // default) is told `true` or `false`.
            match RunCommand::is_switch(&long) {
                Some(false) => flags.extend([flag, on.is_true().to_string()]),
                _ if on.is_true() => flags.push(flag),
                _ => {}
            }
            continue;
        }
        let text = if value.is_instance_of::<PyList>() || value.is_instance_of::<PyTuple>() {
            let items: Vec<String> = value
                .try_iter()?
                .map(|item| item?.str().map(|s| s.to_string()))
                .collect::<PyResult<_>>()?;
            items.join(",")
        } else {
            value.str()?.to_string()
        };
        flags.extend([flag, text]);
    }
    Ok(flags)
}

fn parse(args: Vec<String>) -> PyResult<RunCommand> {
    RunCommand::parse_args(args)
        .map_err(|e| PyValueError::new_err(e.render().to_string().trim_end().to_owned()))
}

fn path_text(path: &std::path::Path) -> PyResult<String> {
    path.to_str()
        .map(str::to_owned)
        .ok_or_else(|| PyValueError::new_err(format!("{}: not a UTF-8 path", path.display())))
}
