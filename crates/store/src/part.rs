//! Part files of a tiled build (divide & conquer, paper §3): the pyramid of the coarse levels
//! and each tile's pyramid, one file each, so that the steps of a build can run in different
//! processes or on different machines and hand their results on through files.
//!
//! A part file is the 8 bytes `CDPPART` and a format byte ([`PART_VERSION`]), then one zstd
//! frame of the value in MessagePack (serde, `rmp-serde`). It is written to a temporary file in
//! the same directory and renamed over the destination: a step run again rewrites its output
//! whole, and a reader never sees half of one. The temporary file's name is unique to the
//! writing process and call ([`part_temp_path`]), so that two attempts of the same step at
//! once (a retried task whose first attempt still runs, possibly on another machine of a shared
//! file system, where process ids repeat) each write their own file and the last rename wins.

use std::io::Write;
use std::path::Path;

use serde::de::DeserializeOwned;
use serde::Serialize;

use crate::StoreError;

/// The first bytes of a part file.
const MAGIC: &[u8; 7] = b"CDPPART";

/// The format of the part files this build writes and reads.
pub const PART_VERSION: u8 = 2;

fn io(path: &Path) -> impl FnOnce(std::io::Error) -> StoreError + '_ {
    move |source| StoreError::Io {
        path: path.to_path_buf(),
        source,
    }
}

/// The temporary file [`write_part`] writes before renaming it to `path`:
/// `.NAME.tmp-PID-NANOS-N` in its directory (the process id, the wall clock in nanoseconds
/// and a per-process count), unique among the processes of every machine sharing the
/// directory. A process killed midway leaves it behind; nothing reads it.
pub fn part_temp_path(path: &Path) -> std::path::PathBuf {
    use std::sync::atomic::{AtomicU64, Ordering};
    static COUNT: AtomicU64 = AtomicU64::new(0);
    let nanos = std::time::SystemTime::now()
        .duration_since(std::time::UNIX_EPOCH)
        .map_or(0, |d| d.as_nanos());
    let name = path
        .file_name()
        .map(|n| n.to_string_lossy().into_owned())
        .unwrap_or_else(|| "part".to_owned());
    let n = COUNT.fetch_add(1, Ordering::Relaxed);
    path.with_file_name(format!(".{name}.tmp-{}-{nanos}-{n}", std::process::id()))
}

/// Writes `value` to the part file `path` (replacing it atomically).
///
/// # Errors
/// [`StoreError::Io`] naming the file.
pub fn write_part<T: Serialize>(path: &Path, value: &T) -> Result<(), StoreError> {
    let bytes = rmp_serde::to_vec(value)
        .map_err(|e| StoreError::Invalid(format!("a part that does not encode: {e}")))?;
    let packed = zstd::bulk::compress(&bytes, 3).map_err(io(path))?;
    let temp = part_temp_path(path);
    let result = (|| {
        let mut f = std::fs::File::create(&temp)?;
        f.write_all(MAGIC)?;
        f.write_all(&[PART_VERSION])?;
        f.write_all(&(bytes.len() as u64).to_le_bytes())?;
        f.write_all(&packed)?;
        f.sync_all()?;
        std::fs::rename(&temp, path)
    })();
    if result.is_err() {
        let _ = std::fs::remove_file(&temp);
    }
    result.map_err(io(path))
}

/// Reads the part file `path`.
///
/// # Errors
/// [`StoreError::Io`] naming the file; [`StoreError::NotAPart`] for a file that is not a
/// part file of this format or does not decode.
pub fn read_part<T: DeserializeOwned>(path: &Path) -> Result<T, StoreError> {
    let data = std::fs::read(path).map_err(io(path))?;
    let bad = |reason: String| StoreError::NotAPart {
        path: path.to_path_buf(),
        reason,
    };
    if data.len() < 16 || &data[..7] != MAGIC {
        return Err(bad("it does not start as one".into()));
    }
    if data[7] != PART_VERSION {
        return Err(bad(format!(
            "part format {}, this build reads {PART_VERSION}",
            data[7]
        )));
    }
    let len = u64::from_le_bytes(data[8..16].try_into().expect("8 bytes")) as usize;
    let bytes = zstd::bulk::decompress(&data[16..], len).map_err(|e| bad(e.to_string()))?;
    if bytes.len() != len {
        return Err(bad("it is cut short".into()));
    }
    rmp_serde::from_slice(&bytes).map_err(|e| bad(e.to_string()))
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_part_reads_back_what_was_written_and_a_bad_one_is_refused() {
        let dir = tempfile::tempdir().unwrap();
        let path = dir.path().join("p.part");
        let value: (Vec<[f64; 4]>, String) = (
            vec![[f64::NEG_INFINITY, -0.0, 1.5e300, f64::INFINITY]],
            "tile".into(),
        );
        write_part(&path, &value).unwrap();
        let back: (Vec<[f64; 4]>, String) = read_part(&path).unwrap();
        assert_eq!(back.0[0].map(f64::to_bits), value.0[0].map(f64::to_bits));
        assert_eq!(back.1, value.1);
        // Rewritten whole, no temporary file left.
        write_part(&path, &value).unwrap();
        assert_eq!(std::fs::read_dir(dir.path()).unwrap().count(), 1);
        // Two writers never share a temporary file.
        assert_ne!(part_temp_path(&path), part_temp_path(&path));
        assert_eq!(part_temp_path(&path).parent(), Some(dir.path()));
        let mut data = std::fs::read(&path).unwrap();
        data.truncate(data.len() - 3);
        std::fs::write(&path, &data).unwrap();
        let e = read_part::<(Vec<[f64; 4]>, String)>(&path).unwrap_err();
        assert!(matches!(e, StoreError::NotAPart { .. }), "{e}");
        std::fs::write(&path, b"not a part file at all").unwrap();
        let e = read_part::<(Vec<[f64; 4]>, String)>(&path).unwrap_err();
        assert!(e.to_string().contains("not a cdp part file"), "{e}");
    }
}
