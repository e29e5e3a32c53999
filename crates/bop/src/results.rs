//! The BOP results CSV, as bop_toolkit's `inout.save_bop_results` writes and
//! `inout.load_bop_results` reads it:
//!
//! ```text
//! scene_id,im_id,obj_id,score,R,t,time
//! 2,8,1,0.93,r11 r12 r13 r21 r22 r23 r31 r32 r33,tx ty tz,0.41
//! ```
//!
//! R is row-major, t in millimetres, time in seconds (the same for all rows
//! of an image; -1 when unknown).

use std::fs::{File, OpenOptions};
use std::io::{Read, Seek, SeekFrom, Write};
use std::path::{Path, PathBuf};

use lie::Se3;

use crate::error::{BopError, Result};
use crate::json::{pose_from_bop, M_PER_MM};

const HEADER: &str = "scene_id,im_id,obj_id,score,R,t,time";

/// One pose estimate.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct ResultRow {
    pub scene_id: u32,
    pub im_id: u32,
    pub obj_id: u32,
    pub score: f64,
    /// Translation in metres (written in millimetres).
    pub cam_from_obj: Se3,
    /// Seconds spent on the image; `None` is written as bop_toolkit's -1.
    pub time_s: Option<f64>,
}

/// Writes a whole results file (header and rows), synced to disk.
pub fn write_results(path: &Path, rows: &[ResultRow]) -> Result<()> {
    ResultsWriter::create(path)?.write_image(rows)
}

/// Appends results image by image, syncing each image's rows to disk before
/// returning, so a run that dies keeps every finished image. The writer
/// holds an exclusive advisory lock on the file while it lives: a second
/// writer of the same file fails with [`BopError::Locked`] instead of
/// writing every row again.
#[derive(Debug)]
pub struct ResultsWriter {
    file: File,
    path: PathBuf,
}

/// Takes the file's exclusive lock without waiting. A file system that
/// has no locks gets none rather than no run.
fn lock(file: &File, path: &Path) -> Result<()> {
    match file.try_lock() {
        Ok(()) => Ok(()),
        Err(std::fs::TryLockError::WouldBlock) => Err(BopError::Locked { path: path.into() }),
        Err(std::fs::TryLockError::Error(e)) if e.kind() == std::io::ErrorKind::Unsupported => Ok(()),
        Err(std::fs::TryLockError::Error(e)) => Err(BopError::io(path, e)),
    }
}

impl ResultsWriter {
    /// A new file with just the header (an existing one is replaced).
    pub fn create(path: &Path) -> Result<Self> {
        // Opened without truncating, so that a file another writer holds is
        // left as it is.
        let mut file = OpenOptions::new()
            .write(true)
            .create(true)
            .truncate(false)
            .open(path)
            .map_err(|e| BopError::io(path, e))?;
        lock(&file, path)?;
        file.set_len(0).map_err(|e| BopError::io(path, e))?;
        writeln!(file, "{HEADER}").map_err(|e| BopError::io(path, e))?;
        Ok(Self {
            file,
            path: path.into(),
        })
    }

    /// Continues an existing results file, e.g. to resume an interrupted run
    /// (read it first with [`read_results`] to skip finished images);
    /// starts a new one when there is none.
    pub fn append(path: &Path) -> Result<Self> {
        let io = |e| BopError::io(path, e);
        let mut file = OpenOptions::new()
            .read(true)
            .append(true)
            .create(true)
            .open(path)
            .map_err(io)?;
        lock(&file, path)?;
        let len = file.metadata().map_err(io)?.len();
        if len == 0 {
            writeln!(file, "{HEADER}").map_err(io)?;
        } else {
            // bop_toolkit writes no newline after the last line.
            let mut last = [0u8];
            file.seek(SeekFrom::End(-1)).map_err(io)?;
            file.read_exact(&mut last).map_err(io)?;
            if last[0] != b'\n' {
                writeln!(file).map_err(io)?;
            }
        }
        Ok(Self {
            file,
            path: path.into(),
        })
    }

    /// Writes the rows of one image and syncs the file.
    pub fn write_image(&mut self, rows: &[ResultRow]) -> Result<()> {
        let text: String = rows.iter().map(format_row).collect();
        let io = |e| BopError::io(&self.path, e);
        self.file.write_all(text.as_bytes()).map_err(io)?;
        self.file.sync_data().map_err(io)
    }
}

/// R to 9 decimals (far inside the orthonormality tolerance on reading),
/// t to a nanometre, score and time exactly.
fn format_row(row: &ResultRow) -> String {
    let r = row.cam_from_obj.rotation.matrix();
    let t_mm = row.cam_from_obj.translation / M_PER_MM;
    let r: Vec<String> = (0..3)
        .flat_map(|i| (0..3).map(move |j| format!("{:.9}", r[(i, j)])))
        .collect();
    let t: Vec<String> = t_mm.iter().map(|v| format!("{v:.6}")).collect();
    let time = row.time_s.unwrap_or(-1.0);
    format!(
        "{},{},{},{},{},{},{}\n",
        row.scene_id,
        row.im_id,
        row.obj_id,
        row.score,
        r.join(" "),
        t.join(" "),
        time
    )
}

/// Reads a results CSV; like bop_toolkit, the header line is optional.
/// The first bad line fails the whole file.
pub fn read_results(path: &Path) -> Result<Vec<ResultRow>> {
    let text = std::fs::read_to_string(path).map_err(|e| BopError::io(path, e))?;
    data_lines(&text)
        .map(|(line_no, line)| {
            let (ids, rest) = parse_ids(path, line_no, line)?;
            parse_pose(path, line_no, rest, ids)
        })
        .collect()
}

/// The numbered (from 1) lines that hold rows: not blank, not the header.
fn data_lines(text: &str) -> impl Iterator<Item = (usize, &str)> {
    text.lines()
        .enumerate()
        .map(|(i, line)| (i + 1, line.trim()))
        .filter(|&(line_no, line)| !line.is_empty() && !(line_no == 1 && line == HEADER))
}

/// A line of a results CSV whose ids parse but whose score, pose or time
/// does not (another method's NaN, a rotation that is no rotation).
#[derive(Debug)]
pub struct BadResultRow {
    pub scene_id: u32,
    pub im_id: u32,
    pub obj_id: u32,
    pub error: BopError,
}

/// As [`read_results`], but a line whose ids parse and the rest does not
/// is returned among the bad rows, for its target alone to fail; a line
/// without the seven fields or valid ids still fails the file, as no
/// target can be named for it. Bad rows come in file order.
pub fn read_results_lenient(path: &Path) -> Result<(Vec<ResultRow>, Vec<BadResultRow>)> {
    let text = std::fs::read_to_string(path).map_err(|e| BopError::io(path, e))?;
    let (mut rows, mut bad) = (Vec::new(), Vec::new());
    for (line_no, line) in data_lines(&text) {
        let (ids, rest) = parse_ids(path, line_no, line)?;
        match parse_pose(path, line_no, rest, ids) {
            Ok(row) => rows.push(row),
            Err(error) => bad.push(BadResultRow { scene_id: ids[0], im_id: ids[1], obj_id: ids[2], error }),
        }
    }
    Ok((rows, bad))
}

fn bad_line(path: &Path, line: usize) -> impl Fn(String) -> BopError + '_ {
    move |reason| BopError::CsvLine { path: path.into(), line, reason }
}

/// scene_id, im_id and obj_id, and the other four fields.
fn parse_ids<'a>(path: &Path, line_no: usize, line: &'a str) -> Result<([u32; 3], [&'a str; 4])> {
    let bad = bad_line(path, line_no);
    let fields: Vec<&str> = line.split(',').collect();
    let &[scene_id, im_id, obj_id, score, r, t, time] = fields.as_slice() else {
        return Err(bad(format!(
            "{} comma-separated fields, expected 7",
            fields.len()
        )));
    };
    let id = |name: &str, s: &str| {
        s.trim()
            .parse::<u32>()
            .map_err(|e| bad(format!("{name} `{s}`: {e}")))
    };
    Ok((
        [id("scene_id", scene_id)?, id("im_id", im_id)?, id("obj_id", obj_id)?],
        [score, r, t, time],
    ))
}

fn parse_pose(path: &Path, line_no: usize, [score, r, t, time]: [&str; 4], ids: [u32; 3]) -> Result<ResultRow> {
    let bad = bad_line(path, line_no);
    let r: [f64; 9] = parse_floats(r).map_err(|e| bad(format!("R: {e}")))?;
    let t_mm: [f64; 3] = parse_floats(t).map_err(|e| bad(format!("t: {e}")))?;
    let [score] = parse_floats(score).map_err(|e| bad(format!("score: {e}")))?;
    let [time] = parse_floats(time).map_err(|e| bad(format!("time: {e}")))?;
    Ok(ResultRow {
        scene_id: ids[0],
        im_id: ids[1],
        obj_id: ids[2],
        score,
        cam_from_obj: pose_from_bop(path, || format!("line {line_no}, R/t"), &r, &t_mm)?,
        time_s: (time >= 0.0).then_some(time),
    })
}

/// Exactly `N` whitespace-separated numbers.
fn parse_floats<const N: usize>(s: &str) -> std::result::Result<[f64; N], String> {
    let values = s
        .split_whitespace()
        .map(|v| v.parse::<f64>().map_err(|e| format!("`{v}`: {e}")))
        .collect::<std::result::Result<Vec<_>, _>>()?;
    let found = values.len();
    values
        .try_into()
        .map_err(|_| format!("{found} numbers, expected {N}"))
}
