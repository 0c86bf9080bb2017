//! Retrieved series on disk, `root/<study UID>/<series UID>/<SOP UID>.dcm`,
//! so that a series opened again is not downloaded again.
//!
//! A series is written into a `.partial-…` folder and renamed into place
//! when every instance has arrived, so a folder under its UIDs is always
//! complete; a failed or cancelled retrieval removes its partial folder.
//! The cache is kept under a size cap by removing the series used least
//! recently (a series folder's modification time is when it was last used).

use std::path::{Path, PathBuf};
use std::time::{Duration, SystemTime};

/// The cap when none is configured.
pub const DEFAULT_MAX_BYTES: u64 = 4 << 30;

/// Partial folders older than this are left over from a process that
/// died mid-retrieval: removed when the cache is next trimmed.
const STALE_PARTIAL: Duration = Duration::from_secs(24 * 3600);

#[derive(Clone, Debug)]
pub struct Cache {
    root: PathBuf,
    max_bytes: u64,
}

impl Cache {
    pub fn new(root: PathBuf, max_bytes: u64) -> Cache {
        Cache { root, max_bytes }
    }

    /// `$XDG_CACHE_HOME/penumbra/dicomweb`, else `~/.cache/penumbra/dicomweb`,
    /// else under the temporary folder.
    pub fn default_root() -> PathBuf {
        let base = std::env::var_os("XDG_CACHE_HOME")
            .filter(|v| !v.is_empty())
            .map(PathBuf::from)
            .or_else(|| std::env::var_os("HOME").filter(|v| !v.is_empty()).map(|h| PathBuf::from(h).join(".cache")))
            .unwrap_or_else(std::env::temp_dir);
        base.join("penumbra").join("dicomweb")
    }

    pub fn root(&self) -> &Path {
        &self.root
    }

    fn series_dir(&self, study: &str, series: &str) -> PathBuf {
        self.root.join(study).join(series)
    }

    /// The complete series if it is cached, marked as used now.
    pub fn lookup(&self, study: &str, series: &str) -> Option<PathBuf> {
        let dir = self.series_dir(study, series);
        dir.is_dir().then(|| {
            touch(&dir);
            dir
        })
    }

    /// An empty folder to retrieve `series` into.
    pub fn begin(&self, series: &str) -> std::io::Result<Partial> {
        std::fs::create_dir_all(&self.root)?;
        let nanos = SystemTime::now().duration_since(SystemTime::UNIX_EPOCH).unwrap_or_default().as_nanos();
        let dir = self.root.join(format!(".partial-{series}-{}-{nanos}", std::process::id()));
        std::fs::create_dir(&dir)?;
        Ok(Partial { dir: Some(dir) })
    }

    /// Moves a complete retrieval into place (where another process put
    /// the same series first, that one is kept) and trims the cache.
    pub fn commit(&self, mut partial: Partial, study: &str, series: &str) -> std::io::Result<PathBuf> {
        let from = partial.dir.take().expect("a partial folder is committed once");
        let to = self.series_dir(study, series);
        let parent = to.parent().expect("a series folder has a study folder");
        std::fs::create_dir_all(parent)?;
        // Another process's trim may remove the study folder, emptied, in between: once more.
        let moved = std::fs::rename(&from, &to)
            .or_else(|_| std::fs::create_dir_all(parent).and_then(|()| std::fs::rename(&from, &to)));
        if let Err(e) = moved {
            let _ = std::fs::remove_dir_all(&from);
            if !to.is_dir() {
                return Err(e);
            }
        }
        touch(&to);
        self.trim(&to);
        Ok(to)
    }

    /// Removes the least recently used series until the cache is within
    /// its cap (never `keep`, the one just opened), and stale partials.
    fn trim(&self, keep: &Path) {
        let mut series = Vec::new();
        for entry in read_dir(&self.root) {
            let name = entry.file_name();
            if name.to_string_lossy().starts_with(".partial-") {
                if age(&entry.path()).is_some_and(|a| a > STALE_PARTIAL) {
                    let _ = std::fs::remove_dir_all(entry.path());
                }
                continue;
            }
            for s in read_dir(&entry.path()) {
                let path = s.path();
                let used = std::fs::metadata(&path).and_then(|m| m.modified()).unwrap_or(SystemTime::UNIX_EPOCH);
                series.push((used, folder_bytes(&path), path));
            }
        }
        let mut total: u64 = series.iter().map(|s| s.1).sum();
        series.sort_by_key(|s| s.0);
        for (_, bytes, path) in series {
            if total <= self.max_bytes {
                break;
            }
            if path != keep && remove(&self.root, &path) {
                total -= bytes;
                // The study's folder goes with its last series.
                if let Some(study) = path.parent() {
                    let _ = std::fs::remove_dir(study);
                }
            }
        }
    }
}

/// Moves a series folder out of its UIDs' place first, so no reader finds
/// it half removed, then removes it.
fn remove(root: &Path, series: &Path) -> bool {
    let nanos = SystemTime::now().duration_since(SystemTime::UNIX_EPOCH).unwrap_or_default().as_nanos();
    let trash = root.join(format!(".partial-removed-{}-{nanos}", std::process::id()));
    std::fs::rename(series, &trash).is_ok() && {
        let _ = std::fs::remove_dir_all(&trash);
        true
    }
}

/// A retrieval in progress: removed unless committed.
pub struct Partial {
    dir: Option<PathBuf>,
}

impl Partial {
    pub fn dir(&self) -> &Path {
        self.dir.as_deref().expect("an uncommitted partial folder")
    }
}

impl Drop for Partial {
    fn drop(&mut self) {
        if let Some(dir) = &self.dir {
            let _ = std::fs::remove_dir_all(dir);
        }
    }
}

fn read_dir(dir: &Path) -> impl Iterator<Item = std::fs::DirEntry> {
    std::fs::read_dir(dir).into_iter().flatten().flatten().filter(|e| e.file_type().is_ok_and(|t| t.is_dir()))
}

fn folder_bytes(dir: &Path) -> u64 {
    std::fs::read_dir(dir).into_iter().flatten().flatten().filter_map(|e| e.metadata().ok()).map(|m| m.len()).sum()
}

fn age(path: &Path) -> Option<Duration> {
    SystemTime::now().duration_since(std::fs::metadata(path).ok()?.modified().ok()?).ok()
}

/// Marks a folder as used now (its modification time).
fn touch(dir: &Path) {
    if let Ok(f) = std::fs::File::open(dir) {
        let _ = f.set_modified(SystemTime::now());
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn add(cache: &Cache, study: &str, series: &str, bytes: usize) -> PathBuf {
        let partial = cache.begin(series).unwrap();
        std::fs::write(partial.dir().join("a.dcm"), vec![0u8; bytes]).unwrap();
        cache.commit(partial, study, series).unwrap()
    }

    fn set_used(dir: &Path, seconds_ago: u64) {
        let f = std::fs::File::open(dir).unwrap();
        f.set_modified(SystemTime::now() - Duration::from_secs(seconds_ago)).unwrap();
    }

    #[test]
    fn the_least_recently_used_series_goes_first() {
        let tmp = tempfile::tempdir().unwrap();
        let cache = Cache::new(tmp.path().to_path_buf(), 2500);
        let a = add(&cache, "1.1", "1.1.1", 1000);
        let b = add(&cache, "1.2", "1.2.1", 1000);
        set_used(&a, 300);
        set_used(&b, 200);
        // Using a makes b the oldest.
        assert_eq!(cache.lookup("1.1", "1.1.1"), Some(a.clone()));
        let c = add(&cache, "1.2", "1.2.2", 1000);
        assert!(a.is_dir() && c.is_dir());
        assert!(!b.exists(), "the least recently used series is removed");
        assert!(tmp.path().join("1.2").is_dir(), "its study folder stays while it holds a series");
        // The one just added stays even when alone over the cap.
        let big = add(&cache, "1.3", "1.3.1", 5000);
        assert!(big.is_dir() && !a.exists() && !c.exists());
        assert!(!tmp.path().join("1.2").exists());
    }

    #[test]
    fn a_retrieval_not_committed_leaves_nothing() {
        let tmp = tempfile::tempdir().unwrap();
        let cache = Cache::new(tmp.path().to_path_buf(), DEFAULT_MAX_BYTES);
        let partial = cache.begin("9.9").unwrap();
        std::fs::write(partial.dir().join("half.dcm"), b"DICM").unwrap();
        drop(partial);
        assert_eq!(std::fs::read_dir(tmp.path()).unwrap().count(), 0);
        assert_eq!(cache.lookup("9", "9.9"), None);
    }
}
