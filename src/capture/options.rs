//! What to read from a capture: cameras, frames, scale, the train/test split and how much of the
//! folder to check on open.

use crate::{Error, Result};
use std::fmt;
use std::str::FromStr;

/// A camera named in `calibration.csv` (`Cam001`) or its 0-based row index in that file.
#[derive(Debug, Clone, PartialEq, Eq)]
pub enum CameraId {
    Name(String),
    Index(usize),
}

impl FromStr for CameraId {
    type Err = Error;
    /// All-digit strings are indices (`0` = the first row), anything else a name.
    fn from_str(s: &str) -> Result<Self> {
        let s = s.trim();
        if s.is_empty() {
            return Err(Error::invalid(
                "camera",
                "a name (Cam001) or a 0-based index",
            ));
        }
        Ok(match s.parse::<usize>() {
            Ok(i) => CameraId::Index(i),
            Err(_) => CameraId::Name(s.to_string()),
        })
    }
}

impl fmt::Display for CameraId {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        match self {
            CameraId::Name(n) => write!(f, "{n}"),
            CameraId::Index(i) => write!(f, "#{i}"),
        }
    }
}

/// Parses a comma-separated camera list: `Cam001,Cam005` or `0,4,7` (mixing is allowed).
pub fn parse_camera_list(s: &str) -> Result<Vec<CameraId>> {
    s.split(',').map(CameraId::from_str).collect()
}

/// Frame numbers `start, start + step, …` below `end` (all frames to the last when `end` is
/// `None`), in the capture's own numbering.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct FrameRange {
    pub start: u32,
    pub end: Option<u32>,
    step: u32,
}

impl Default for FrameRange {
    fn default() -> Self {
        FrameRange {
            start: 0,
            end: None,
            step: 1,
        }
    }
}

impl FrameRange {
    /// A range with `step ≥ 1` and `start < end`.
    pub fn new(start: u32, end: Option<u32>, step: u32) -> Result<Self> {
        if step == 0 {
            return Err(Error::invalid("frame range", "a step ≥ 1, got 0"));
        }
        if let Some(end) = end
            && end <= start
        {
            return Err(Error::invalid(
                "frame range",
                format!("start < end, got {start}:{end}"),
            ));
        }
        Ok(FrameRange { start, end, step })
    }

    pub fn step(&self) -> u32 {
        self.step
    }

    /// Whether frame number `f` is selected.
    pub fn contains(&self, f: u32) -> bool {
        f >= self.start
            && self.end.is_none_or(|e| f < e)
            && (f - self.start).is_multiple_of(self.step)
    }
}

impl FromStr for FrameRange {
    type Err = Error;
    /// `start:end[:step]` with either bound optional (`15:`, `:200`, `0:400:2`, `::5`), or a single
    /// frame number `N` (= `N:N+1`).
    fn from_str(s: &str) -> Result<Self> {
        let bad = || {
            Error::invalid(
                "frame range",
                format!("start:end[:step] (e.g. 0:200:2) or one frame number, got {s:?}"),
            )
        };
        let parts: Vec<&str> = s.trim().split(':').collect();
        let num = |p: &str| -> Result<Option<u32>> {
            let p = p.trim();
            if p.is_empty() {
                Ok(None)
            } else {
                p.parse().map(Some).map_err(|_| bad())
            }
        };
        match parts.as_slice() {
            [one] => {
                let f = num(one)?.ok_or_else(bad)?;
                FrameRange::new(f, Some(f + 1), 1)
            }
            [a, b] => FrameRange::new(num(a)?.unwrap_or(0), num(b)?, 1),
            [a, b, c] => FrameRange::new(num(a)?.unwrap_or(0), num(b)?, num(c)?.unwrap_or(1)),
            _ => Err(bad()),
        }
    }
}

/// How the selected cameras are divided into training and test views.
#[derive(Debug, Clone, PartialEq, Eq, Default)]
pub enum SplitSpec {
    /// Every selected camera trains; none is held out.
    #[default]
    AllTrain,
    /// `n` evenly distributed training cameras (see [`crate::capture::split::farthest_point_views`]),
    /// the rest for testing (PICA trains on 25 "evenly distributed" ActorsHQ cameras).
    EvenTrain(usize),
    /// These cameras train, the rest test.
    TrainCameras(Vec<CameraId>),
    /// These cameras test, the rest train.
    TestCameras(Vec<CameraId>),
    /// The official ActorsHQ `siggraph_test` cameras (humanrf `evaluation/presets.py`) test, the
    /// rest train.
    SiggraphTest,
}

/// How many image headers [`crate::capture::Capture::open`] reads.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
pub enum HeaderCheck {
    /// The first and last selected frame of every camera (rgb, mask and cloth mask). Every other
    /// image's size is still checked when its view is read.
    #[default]
    Sample,
    /// Every selected image (in parallel; a few seconds for a full ActorsHQ sequence).
    All,
}

/// Options for [`crate::capture::Capture::open`].
#[derive(Debug, Clone, PartialEq, Eq, Default)]
pub struct CaptureOptions {
    /// Image downscale factor. `None`: the folder's own (`4x/` → 4), else 1. With `Some(s)` on a
    /// folder that holds `{s}x/`, that sub-folder is read.
    pub scale: Option<u32>,
    /// Cameras to read (`None` = all, in calibration order); the order given is kept.
    pub cameras: Option<Vec<CameraId>>,
    pub frames: FrameRange,
    pub split: SplitSpec,
    pub header_check: HeaderCheck,
}
