//! Text outputs written row by row (`metrics.csv`, `bed_profile.csv`, a plug-in's
//! own tables), each flushed as it grows so that an interrupted run keeps every row
//! written so far.
//!
//! The resource remembers how many bytes each file holds. A checkpoint saves those
//! lengths; on resume the files are cut back to them — rows written after the
//! checkpoint, by a run that was later killed, are dropped — and continued, so the
//! resumed run's files are byte-identical to an uninterrupted run's.

use std::collections::BTreeMap;
use std::fs::{File, OpenOptions};
use std::io::{BufWriter, Seek, SeekFrom, Write};
use std::path::Path;

use anyhow::{Context, Result, bail};
use bevy_ecs::prelude::Resource;
use serde::{Deserialize, Serialize};

/// One output file.
#[derive(Debug, Default, Serialize, Deserialize)]
struct TextOutput {
    /// Bytes written and flushed so far.
    bytes: u64,
    #[serde(skip)]
    out: Option<BufWriter<File>>,
}

/// The run's text outputs, by file name in the output directory.
#[derive(Resource, Debug, Default, Serialize, Deserialize)]
pub struct TextOutputs {
    files: BTreeMap<String, TextOutput>,
}

impl TextOutputs {
    /// Appends `text` to `directory/name` and flushes it; a new file starts with
    /// `header` (a line, without its newline).
    pub fn append(&mut self, directory: &Path, name: &str, header: &str, text: &str) -> Result<()> {
        let output = self.files.entry(name.to_owned()).or_default();
        if output.out.is_none() {
            let path = directory.join(name);
            let file =
                File::create(&path).with_context(|| format!("cannot create {}", path.display()))?;
            let mut out = BufWriter::new(file);
            writeln!(out, "{header}")?;
            output.bytes = header.len() as u64 + 1;
            output.out = Some(out);
        }
        let out = output.out.as_mut().expect("opened above");
        out.write_all(text.as_bytes())
            .and_then(|()| out.flush())
            .with_context(|| format!("cannot write {}", directory.join(name).display()))?;
        output.bytes += text.len() as u64;
        Ok(())
    }

    /// After a resume: cuts each file back to its length at the checkpoint and opens
    /// it for appending.
    pub fn reopen(&mut self, directory: &Path) -> Result<()> {
        for (name, output) in &mut self.files {
            let path = directory.join(name);
            let mut file = OpenOptions::new()
                .write(true)
                .open(&path)
                .with_context(|| format!("cannot reopen {} to resume", path.display()))?;
            let length = file.metadata()?.len();
            if length < output.bytes {
                bail!(
                    "{} holds {length} bytes, fewer than the {} it held at the checkpoint: it was changed since, the run cannot be resumed",
                    path.display(),
                    output.bytes
                );
            }
            file.set_len(output.bytes)?;
            file.seek(SeekFrom::End(0))?;
            output.out = Some(BufWriter::new(file));
        }
        Ok(())
    }
}
