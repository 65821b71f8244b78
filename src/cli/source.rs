//! An avatar given on the command line: a trained run folder (with its capture) or a portable
//! avatar file (`pica avatar export`; no capture, so no capture cameras).

use anyhow::{Context, bail};
use pica::avatar::Avatar;
use pica::avatar::file::load_avatar_file;
use pica::body::BodyModel;
use pica::capture::{Camera, Capture};
use pica::config::BackendKind;
use pica::train::data::body_model_path;
use pica::train::run::load_run;
use std::path::{Path, PathBuf};

/// A loaded avatar and what the commands need around it.
pub struct AvatarSource {
    pub avatar: Avatar,
    /// The body model it was trained on.
    pub body: BodyModel,
    /// Composited behind renders (the training config's `data.background`).
    pub background: [f32; 3],
    /// The run's capture (`None` for an avatar file).
    pub capture: Option<Capture>,
    pub path: PathBuf,
}

impl AvatarSource {
    /// `path` as a run folder (`capture` overrides its run.json) or an avatar file; `role` names
    /// it in errors ("the wearer (--avatar)").
    pub fn load(path: &Path, capture: Option<&Path>, role: &str) -> anyhow::Result<Self> {
        // A file is read as an avatar file (its content checked there); a folder as a run.
        if path.is_file() {
            if capture.is_some() {
                bail!(
                    "{role} {}: an avatar file carries no capture; --capture applies to run folders",
                    path.display()
                );
            }
            let device = pica::backend::device(BackendKind::Ndarray)?;
            let file = load_avatar_file(path, &device).with_context(|| {
                format!("loading {role} from the avatar file {}", path.display())
            })?;
            return Ok(Self {
                avatar: file.avatar,
                body: file.body_model,
                background: file.info.background,
                capture: None,
                path: path.to_path_buf(),
            });
        }
        if !path.is_dir() {
            bail!(
                "{role} {}: expected a run folder (pica train --out RUN) or an avatar file \
                 (pica avatar export), found nothing there",
                path.display()
            );
        }
        let loaded = load_run(path, capture)
            .with_context(|| format!("loading {role} from the run {}", path.display()))?;
        let body_path = body_model_path(&loaded.capture, &loaded.config.data);
        let body = BodyModel::load_npz(&body_path)
            .with_context(|| format!("loading the {role}'s body model {}", body_path.display()))?;
        Ok(Self {
            avatar: loaded.avatar,
            body,
            background: loaded.config.data.background,
            capture: Some(loaded.capture),
            path: path.to_path_buf(),
        })
    }

    /// The view camera `name` (a capture camera, or `None` for "orbit"); an avatar file has
    /// only the orbit.
    pub fn camera(&self, name: &str) -> anyhow::Result<Option<Camera>> {
        match &self.capture {
            Some(c) => super::animate::view_camera(c, name),
            None if name == "orbit" => Ok(None),
            None => bail!(
                "--camera {name}: {} is an avatar file, which carries no capture cameras; use \
                 --camera orbit",
                self.path.display()
            ),
        }
    }

    /// The default view: the capture's first camera, or the orbit for an avatar file.
    pub fn default_camera_name(&self) -> String {
        self.capture
            .as_ref()
            .and_then(|c| c.cameras().first().map(|c| c.name.clone()))
            .unwrap_or_else(|| "orbit".to_string())
    }
}
