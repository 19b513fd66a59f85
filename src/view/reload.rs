//! Live reload: the scene file and the meshes it names are watched (their
//! folders, so an editor that saves by writing a new file and renaming it over
//! the old one is seen too). After a change, the files must be quiet for
//! [`QUIET`] before they are read; a scene that does not load then is looked at
//! once more after [`RETRY`] before its error is reported, so an editor saving
//! in two steps (truncate, then write) never shows a transient error. Loading
//! (parsing, checking, reading meshes) happens on the watcher's own thread, so
//! the window never waits for it.

use crate::scene::Scene;
use notify::Watcher as _;
use std::collections::BTreeMap;
use std::hash::{Hash, Hasher};
use std::path::{Path, PathBuf};
use std::sync::mpsc;
use std::time::{Duration, Instant};

/// How long the files must be unchanged before they are read.
pub const QUIET: Duration = Duration::from_millis(150);
/// How long to wait before reading a scene that failed to load once more.
pub const RETRY: Duration = Duration::from_millis(400);

/// What a change of the watched files gave.
#[derive(Debug)]
pub enum Reload {
    /// A usable scene, and what changed in it (`control.attraction: 30 -> 12`,
    /// or which mesh files), for the log.
    Loaded { scene: Box<Scene>, changes: Vec<String> },
    /// The files changed but make no usable scene: the message `wisp run` gives.
    Failed(String),
    /// After a failure, the files are back to the scene that is running.
    Recovered,
}

/// Loads the scene file (with the viewer's overrides), or says why not.
pub type Loader = Box<dyn Fn(&Path) -> Result<Scene, String> + Send>;

enum Msg {
    Fs(notify::Result<notify::Event>),
    Stop,
}

/// The watching thread; dropping it stops the thread.
pub struct Watcher {
    tx: mpsc::Sender<Msg>,
    thread: Option<std::thread::JoinHandle<()>>,
}

impl Drop for Watcher {
    fn drop(&mut self) {
        let _ = self.tx.send(Msg::Stop);
        if let Some(t) = self.thread.take() {
            let _ = t.join();
        }
    }
}

/// The mesh files a scene names, resolved against the scene's folder.
pub fn mesh_files(scene: &Scene) -> Vec<PathBuf> {
    let mut v = Vec::new();
    for t in &scene.targets {
        if let Some(m) = &t.mesh {
            v.push(scene.resolve(m));
        }
        v.extend(t.mesh_keyframes.iter().map(|k| scene.resolve(&k.file)));
    }
    for e in &scene.emitters {
        if let Some(m) = &e.mesh {
            v.push(scene.resolve(m));
        }
        v.extend(e.mesh_keyframes.iter().map(|k| scene.resolve(&k.file)));
    }
    v
}

/// `dir/name` with `dir` made absolute and canonical, as the watcher reports it.
fn watched_name(p: &Path) -> Option<(PathBuf, PathBuf)> {
    let parent = match p.parent() {
        Some(d) if !d.as_os_str().is_empty() => d,
        _ => Path::new("."),
    };
    let dir = parent.canonicalize().ok()?;
    let full = dir.join(p.file_name()?);
    Some((dir, full))
}

/// The files' contents, hashed (None for one that cannot be read).
fn fingerprint(files: &[PathBuf]) -> Vec<Option<u64>> {
    files
        .iter()
        .map(|f| {
            let bytes = std::fs::read(f).ok()?;
            let mut h = std::collections::hash_map::DefaultHasher::new();
            bytes.hash(&mut h);
            Some(h.finish())
        })
        .collect()
}

/// Leaf values of a TOML document by dotted key (`target[0].radius`).
fn leaves(prefix: &str, v: &toml::Value, out: &mut BTreeMap<String, String>) {
    match v {
        toml::Value::Table(t) => {
            for (k, v) in t {
                let key = if prefix.is_empty() {
                    k.clone()
                } else {
                    format!("{prefix}.{k}")
                };
                leaves(&key, v, out);
            }
        }
        toml::Value::Array(a) if a.iter().all(|x| x.is_table()) && !a.is_empty() => {
            for (i, v) in a.iter().enumerate() {
                leaves(&format!("{prefix}[{i}]"), v, out);
            }
        }
        other => {
            out.insert(prefix.to_string(), other.to_string());
        }
    }
}

/// The keys whose values differ between two scene texts, as `key: old -> new`.
pub fn changed_keys(old: &str, new: &str) -> Vec<String> {
    let parse = |s: &str| {
        let mut m = BTreeMap::new();
        if let Ok(t) = s.parse::<toml::Table>() {
            leaves("", &toml::Value::Table(t), &mut m);
        }
        m
    };
    let (a, b) = (parse(old), parse(new));
    let mut keys: Vec<&String> = a.keys().chain(b.keys()).collect();
    keys.sort();
    keys.dedup();
    keys.into_iter()
        .filter(|k| a.get(*k) != b.get(*k))
        .map(|k| {
            let show = |v: Option<&String>| v.cloned().unwrap_or_else(|| "(unset)".into());
            format!("{k}: {} -> {}", show(a.get(k)), show(b.get(k)))
        })
        .collect()
}

struct State {
    path: PathBuf,
    load: Loader,
    send: Box<dyn Fn(Reload) + Send>,
    watcher: notify::RecommendedWatcher,
    dirs: Vec<PathBuf>,
    /// The scene file and its meshes, as the watcher names them.
    names: Vec<PathBuf>,
    /// The scene file and its meshes as the scene names them.
    files: Vec<PathBuf>,
    text: String,
    good: Vec<Option<u64>>,
    /// The fingerprint whose error was reported last (not reported twice).
    failed: Option<Vec<Option<u64>>>,
}

impl State {
    fn watch_files(&mut self, files: Vec<PathBuf>) {
        self.names.clear();
        for f in &files {
            if let Some((dir, name)) = watched_name(f) {
                if !self.dirs.contains(&dir) {
                    match self.watcher.watch(&dir, notify::RecursiveMode::NonRecursive) {
                        Ok(()) => self.dirs.push(dir),
                        Err(e) => eprintln!("wisp: view: cannot watch {}: {e}", dir.display()),
                    }
                }
                self.names.push(name);
            }
        }
        self.files = files;
    }

    fn relevant(&self, ev: &notify::Event) -> bool {
        use notify::EventKind as K;
        let kind = matches!(ev.kind, K::Create(_) | K::Modify(_) | K::Remove(_) | K::Any)
            || matches!(
                ev.kind,
                K::Access(notify::event::AccessKind::Close(notify::event::AccessMode::Write))
            );
        kind && ev.paths.iter().any(|p| self.names.iter().any(|n| n == p))
    }

    /// Read the files; true when it should be tried again after [`RETRY`].
    fn reload(&mut self, retried: bool) -> bool {
        let now = fingerprint(&self.files);
        if now == self.good {
            // Touched, not changed; or changed back after a broken edit.
            if self.failed.take().is_some() {
                (self.send)(Reload::Recovered);
            }
            return false;
        }
        match (self.load)(&self.path) {
            Ok(scene) => {
                let text = std::fs::read_to_string(&self.path).unwrap_or_default();
                let mut changes = changed_keys(&self.text, &text);
                let meshes = mesh_files(&scene);
                let old_meshes = &self.files[1..];
                let (fa, fb) = (&self.good[1..], &now[1..]);
                for (i, m) in old_meshes.iter().enumerate() {
                    if meshes.contains(m) && fa.get(i) != fb.get(i) {
                        changes.push(format!("{} changed", m.display()));
                    }
                }
                let mut files = vec![self.path.clone()];
                files.extend(meshes);
                self.watch_files(files);
                self.good = fingerprint(&self.files);
                self.text = text;
                self.failed = None;
                (self.send)(Reload::Loaded {
                    scene: Box::new(scene),
                    changes,
                });
                false
            }
            Err(_) if !retried => true,
            Err(e) => {
                if self.failed.as_ref() != Some(&now) {
                    self.failed = Some(now);
                    (self.send)(Reload::Failed(e));
                }
                false
            }
        }
    }
}

impl Watcher {
    /// Watch `scene`'s file (at `path`) and meshes; each change that settles
    /// is loaded with `load` and its outcome given to `send` (on the watcher's
    /// thread).
    pub fn start(
        path: &Path,
        scene: &Scene,
        load: Loader,
        send: impl Fn(Reload) + Send + 'static,
    ) -> Result<Watcher, String> {
        let (tx, rx) = mpsc::channel();
        let fs_tx = tx.clone();
        let watcher = notify::recommended_watcher(move |ev| {
            let _ = fs_tx.send(Msg::Fs(ev));
        })
        .map_err(|e| format!("cannot watch files: {e}"))?;
        let mut files = vec![path.to_path_buf()];
        files.extend(mesh_files(scene));
        let mut st = State {
            path: path.to_path_buf(),
            load,
            send: Box::new(send),
            watcher,
            dirs: Vec::new(),
            names: Vec::new(),
            files: Vec::new(),
            text: std::fs::read_to_string(path).unwrap_or_default(),
            good: fingerprint(&files),
            failed: None,
        };
        st.watch_files(files);
        if st.dirs.is_empty() {
            return Err(format!("cannot watch {}", path.display()));
        }
        let thread = std::thread::Builder::new()
            .name("wisp-reload".into())
            .spawn(move || {
                let mut due: Option<Instant> = None;
                let mut retried = false;
                loop {
                    let wait = due
                        .map(|d| d.saturating_duration_since(Instant::now()))
                        .unwrap_or(Duration::from_secs(3600));
                    match rx.recv_timeout(wait) {
                        Ok(Msg::Fs(Ok(ev))) => {
                            if st.relevant(&ev) {
                                due = Some(Instant::now() + QUIET);
                                retried = false;
                            }
                        }
                        Ok(Msg::Fs(Err(e))) => eprintln!("wisp: view: file watching: {e}"),
                        Ok(Msg::Stop) | Err(mpsc::RecvTimeoutError::Disconnected) => break,
                        Err(mpsc::RecvTimeoutError::Timeout) => {
                            due = None;
                            if st.reload(retried) {
                                retried = true;
                                due = Some(Instant::now() + RETRY);
                            } else {
                                retried = false;
                            }
                        }
                    }
                }
            })
            .map_err(|e| format!("cannot start the file watcher: {e}"))?;
        Ok(Watcher {
            tx,
            thread: Some(thread),
        })
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn changed_keys_name_the_key_and_both_values() {
        let a = "frames = 9\n[control]\nattraction = 30.0\n[[target]]\nradius = 0.5\n";
        let b = "frames = 9\n[control]\nattraction = 12.0\n[[target]]\nradius = 0.4\n";
        assert_eq!(
            changed_keys(a, b),
            vec!["control.attraction: 30.0 -> 12.0", "target[0].radius: 0.5 -> 0.4"]
        );
        assert_eq!(changed_keys(a, a), Vec::<String>::new());
        assert_eq!(changed_keys("", "seed = 3"), vec!["seed: (unset) -> 3"]);
    }

    const SCENE: &str = "frames = 4\n[domain]\nmin = [-1.0, -1.0, -1.0]\nmax = [1.0, 1.0, 1.0]\ncells = 32\n\
        [[emitter]]\nshape = \"box\"\ncenter = [0.0, 0.0, 0.0]\nsize = [0.5, 0.5, 0.5]\nmarkers = 100\n\
        [control]\ncount = 10\nattraction = 30.0\n[[target]]\nshape = \"sphere\"\nradius = 0.5\n";

    /// Wait for the next message (or fail after a while).
    fn next(rx: &mpsc::Receiver<Reload>) -> Reload {
        rx.recv_timeout(Duration::from_secs(10))
            .expect("no reload message within 10 s")
    }

    #[test]
    fn edits_are_loaded_broken_ones_reported_once_and_half_writes_not_at_all() {
        let dir = std::env::temp_dir().join(format!("wisp-reload-{}", std::process::id()));
        std::fs::create_dir_all(&dir).unwrap();
        let path = dir.join("s.toml");
        std::fs::write(&path, SCENE).unwrap();
        let scene = Scene::load(&path).unwrap();
        let (tx, rx) = mpsc::channel();
        let load: Loader = Box::new(|p| Scene::load(p).map_err(|e| e.to_string()));
        let w = Watcher::start(&path, &scene, load, move |r| {
            let _ = tx.send(r);
        })
        .unwrap();

        // A valid edit, written by rename (as many editors save).
        let tmp = dir.join(".s.toml.tmp");
        std::fs::write(&tmp, SCENE.replace("attraction = 30.0", "attraction = 12.0")).unwrap();
        std::fs::rename(&tmp, &path).unwrap();
        match next(&rx) {
            Reload::Loaded { scene, changes } => {
                assert_eq!(scene.control.attraction, 12.0);
                assert_eq!(changes, vec!["control.attraction: 30.0 -> 12.0"]);
            }
            other => panic!("{other:?}"),
        }

        // A two-step save: truncated first, then the whole text a moment later
        // (inside the retry window): no error is reported, the edit is loaded.
        std::fs::write(&path, "").unwrap();
        std::thread::sleep(QUIET + Duration::from_millis(100));
        std::fs::write(&path, SCENE.replace("attraction = 30.0", "attraction = 20.0")).unwrap();
        match next(&rx) {
            Reload::Loaded { scene, .. } => assert_eq!(scene.control.attraction, 20.0),
            other => panic!("a half-written file was reported: {other:?}"),
        }

        // A broken edit: reported, with wisp run's message (file, line, key).
        std::fs::write(&path, SCENE.replace("attraction = 30.0", "attraction = \"strong\"")).unwrap();
        match next(&rx) {
            Reload::Failed(m) => {
                assert!(m.contains("s.toml") && m.contains("attraction"), "{m}");
                assert_eq!(m, Scene::load(&path).unwrap_err().to_string());
            }
            other => panic!("{other:?}"),
        }
        // Touched again with the same broken text: not reported twice.
        std::fs::write(&path, SCENE.replace("attraction = 30.0", "attraction = \"strong\"")).unwrap();
        assert!(rx.recv_timeout(QUIET + RETRY + Duration::from_millis(500)).is_err());
        // Back to the running scene's text: the error is withdrawn, nothing reloads.
        std::fs::write(&path, SCENE.replace("attraction = 30.0", "attraction = 20.0")).unwrap();
        assert!(matches!(next(&rx), Reload::Recovered));
        drop(w);
        let _ = std::fs::remove_dir_all(&dir);
    }
}
