//! The per-user home, private directories, the shared-memory token, hardening of what iceoryx2
//! creates, and clean-up of only what is ours (the threat model in the module docs of [`super`]).

use super::*;
#[allow(unused_imports)]
use iceoryx2::config::Config;
#[allow(unused_imports)]
use iceoryx2::node::NodeView;
#[allow(unused_imports)]
use iceoryx2::prelude::*;
#[allow(unused_imports)]
use std::os::unix::fs::{DirBuilderExt, MetadataExt, OpenOptionsExt, PermissionsExt};
#[allow(unused_imports)]
use std::path::PathBuf;

pub(crate) fn uid() -> u32 {
    // SAFETY: getuid has no failure mode and touches no memory.
    unsafe { libc::getuid() }
}

/// Where this user's deployments live (not created; see [`home`]).
pub fn home_path() -> PathBuf {
    if let Some(d) = std::env::var_os(RUNTIME_DIR_ENV).filter(|d| !d.is_empty()) {
        return PathBuf::from(d);
    }
    if let Some(d) = std::env::var_os("XDG_RUNTIME_DIR").filter(|d| !d.is_empty()) {
        return PathBuf::from(d).join("ramp");
    }
    PathBuf::from(format!("/tmp/ramp-{}", uid()))
}

pub(crate) fn owner_name(uid: u32) -> String {
    // SAFETY: getpwuid returns a pointer to static storage or null; read at once.
    let pw = unsafe { libc::getpwuid(uid) };
    if pw.is_null() {
        return format!("uid {uid}");
    }
    // SAFETY: pw_name of a non-null passwd entry is a valid C string.
    let name = unsafe { std::ffi::CStr::from_ptr((*pw).pw_name) };
    format!("{} (uid {uid})", name.to_string_lossy())
}

/// Checks that `dir` is a real directory (not a link), owned by us, with no group or other
/// permission bits.
pub fn check_private_dir(dir: &std::path::Path) -> Result<(), DeploymentError> {
    let m = std::fs::symlink_metadata(dir).map_err(|source| DeploymentError::Io {
        what: dir.display().to_string(),
        source,
    })?;
    let what = if m.file_type().is_symlink() {
        Some("is a symbolic link")
    } else if !m.is_dir() {
        Some("is not a directory")
    } else if m.uid() != uid() {
        Some("belongs to another user")
    } else if m.mode() & 0o077 != 0 {
        Some("is open to group or other users")
    } else {
        None
    };
    match what {
        None => Ok(()),
        Some(w) => Err(DeploymentError::Refused(format!(
            "{} {w} (owner {}, mode {:o}); refusing to use it. Remove it if it is yours, or set \
             {RUNTIME_DIR_ENV} to a private directory",
            dir.display(),
            owner_name(m.uid()),
            m.mode() & 0o7777
        ))),
    }
}

/// Creates `dir` (0700) unless it exists, then checks it ([`check_private_dir`]).
pub(crate) fn private_dir(dir: &std::path::Path) -> Result<(), DeploymentError> {
    match std::fs::DirBuilder::new().mode(0o700).create(dir) {
        Ok(()) => {}
        Err(e) if e.kind() == std::io::ErrorKind::AlreadyExists => {}
        Err(e) => {
            return Err(DeploymentError::Io {
                what: format!("cannot create {}", dir.display()),
                source: e,
            })
        }
    }
    check_private_dir(dir)
}

/// The per-user home, created and checked.
pub fn home() -> Result<PathBuf, DeploymentError> {
    let h = home_path();
    if let Some(parent) = h.parent() {
        if std::env::var_os(RUNTIME_DIR_ENV).is_none()
            && std::env::var_os("XDG_RUNTIME_DIR").is_some()
        {
            // $XDG_RUNTIME_DIR itself must be ours and private too.
            check_private_dir(parent)?;
        }
    }
    private_dir(&h)?;
    Ok(h)
}

/// The deployment's token: read from its directory, or created there (exclusively, 0600,
/// never through a link) by the first process of the deployment.
pub(crate) fn token(dir: &std::path::Path) -> Result<String, DeploymentError> {
    let p = dir.join(TOKEN_FILE);
    let err = |source: std::io::Error| DeploymentError::Io {
        what: p.display().to_string(),
        source,
    };
    let mut raw = [0u8; 8];
    // SAFETY: getrandom writes at most raw.len() bytes into raw.
    let got = unsafe { libc::getrandom(raw.as_mut_ptr().cast(), raw.len(), 0) };
    if got == raw.len() as isize {
        let fresh: String = raw.iter().map(|b| format!("{b:02x}")).collect();
        // Written whole under a private name, then linked into place: a process starting at the
        // same moment sees no token or a complete one, never an empty file. `link` does not
        // replace an existing token (the first process's wins).
        let tmp = dir.join(format!(".{TOKEN_FILE}.{}.{fresh}", std::process::id()));
        match write_whole(&tmp, &p, fresh.as_bytes(), |a, b| std::fs::hard_link(a, b)) {
            Ok(()) => return Ok(fresh),
            Err(e) if e.kind() == std::io::ErrorKind::AlreadyExists => {}
            Err(e) => return Err(err(e)),
        }
    }
    let f = std::fs::OpenOptions::new()
        .read(true)
        .custom_flags(libc::O_NOFOLLOW)
        .open(&p)
        .map_err(err)?;
    let m = f.metadata().map_err(err)?;
    if !m.is_file() || m.uid() != uid() || m.mode() & 0o077 != 0 {
        return Err(DeploymentError::Refused(format!(
            "{} is not a private file of ours (owner {}, mode {:o}); refusing to use it",
            p.display(),
            owner_name(m.uid()),
            m.mode() & 0o7777
        )));
    }
    let mut t = String::new();
    use std::io::Read;
    (&f).take(64).read_to_string(&mut t).map_err(err)?;
    let t = t.trim().to_string();
    if t.len() != 16 || !t.bytes().all(|b| b.is_ascii_hexdigit()) {
        return Err(DeploymentError::Refused(format!(
            "{}: not a deployment token",
            p.display()
        )));
    }
    Ok(t)
}

/// Writes `data` to the new private file `tmp` (0600, exclusive, never through a link), puts it
/// at `dest` with `place` (`hard_link`: only if `dest` does not exist; `rename`: replacing it),
/// and removes `tmp`: a reader sees no file or a whole one.
pub(crate) fn write_whole(
    tmp: &std::path::Path,
    dest: &std::path::Path,
    data: &[u8],
    place: fn(&std::path::Path, &std::path::Path) -> std::io::Result<()>,
) -> std::io::Result<()> {
    let written = std::fs::OpenOptions::new()
        .write(true)
        .create_new(true)
        .mode(0o600)
        .custom_flags(libc::O_NOFOLLOW)
        .open(tmp)
        .and_then(|mut f| {
            use std::io::Write;
            f.write_all(data)
        });
    let placed = written.and_then(|_| place(tmp, dest));
    let _ = std::fs::remove_file(tmp);
    placed
}

/// Removes group and other bits from what iceoryx2 made in the deployment's directory (it makes
/// `nodes/` and `services/` 0750), walking without following links and touching only our own
/// entries, through descriptors opened with `O_NOFOLLOW`.
pub(crate) fn secure_root(name: &str, tightened: &mut Vec<PathBuf>) {
    fn walk(dir: &std::path::Path, tightened: &mut Vec<PathBuf>) {
        let Ok(rd) = std::fs::read_dir(dir) else {
            return;
        };
        for e in rd.flatten() {
            let (Ok(ft), Ok(m)) = (e.file_type(), e.metadata()) else {
                continue;
            };
            if ft.is_symlink() || m.uid() != uid() {
                continue;
            }
            let p = e.path();
            if m.mode() & 0o077 != 0 {
                let want = if ft.is_dir() { 0o700 } else { m.mode() & 0o700 };
                let opened = std::fs::OpenOptions::new()
                    .read(true)
                    .custom_flags(
                        libc::O_NOFOLLOW | if ft.is_dir() { libc::O_DIRECTORY } else { 0 },
                    )
                    .open(&p);
                // Sockets cannot be opened; their bits come from our umask (077) anyway.
                if let Ok(f) = opened {
                    if f.set_permissions(std::fs::Permissions::from_mode(want))
                        .is_ok()
                    {
                        tightened.push(p.clone());
                    }
                }
            }
            if ft.is_dir() {
                walk(&p, tightened);
            }
        }
    }
    let root = PathBuf::from(root_path(name).trim_end_matches('/'));
    if check_private_dir(&root).is_ok() {
        walk(&root, tightened);
    }
}

/// Makes the deployment's files private and checks that nothing foreign is among them: in its
/// directory, group and other bits are removed from our own entries; in /dev/shm every file
/// with its prefix must be ours (else an error naming it), and group or other bits on ours
/// (iceoryx2 makes its management file 0666) are removed. Called after a node and after the
/// ports are created. Returns what was tightened.
pub fn secure(name: &str) -> Result<Vec<PathBuf>, DeploymentError> {
    let pre = prefix(name)?;
    let mut tightened = Vec::new();
    secure_root(name, &mut tightened);
    let rd = match std::fs::read_dir("/dev/shm") {
        Ok(rd) => rd,
        Err(_) => return Ok(tightened),
    };
    for e in rd.flatten() {
        if !e.file_name().to_string_lossy().starts_with(&pre) {
            continue;
        }
        let p = e.path();
        let Ok(m) = std::fs::symlink_metadata(&p) else {
            continue;
        };
        if m.uid() != uid() || !m.is_file() {
            return Err(DeploymentError::Refused(format!(
                "{} is not ours (owner {}, mode {:o}); refusing to run beside it",
                p.display(),
                owner_name(m.uid()),
                m.mode() & 0o7777
            )));
        }
        if m.mode() & 0o077 != 0 {
            // Through a descriptor opened without following links: the file we checked.
            if let Ok(f) = std::fs::OpenOptions::new()
                .read(true)
                .custom_flags(libc::O_NOFOLLOW)
                .open(&p)
            {
                if f.set_permissions(std::fs::Permissions::from_mode(0o600))
                    .is_ok()
                {
                    tightened.push(p);
                }
            }
        }
    }
    Ok(tightened)
}

/// Files of deployment `name` left on disk that are ours: under its root path (walked without
/// following links; the token excluded) and in /dev/shm with its prefix.
pub fn leftover_files(name: &str) -> Vec<PathBuf> {
    let mut out = Vec::new();
    fn walk(dir: &std::path::Path, top: bool, out: &mut Vec<PathBuf>) {
        let Ok(rd) = std::fs::read_dir(dir) else {
            return;
        };
        for e in rd.flatten() {
            // The entry's own type: a link to a directory is a link, not a directory.
            let Ok(ft) = e.file_type() else { continue };
            let n = e.file_name();
            let n = n.to_string_lossy();
            if top && (n.starts_with(TOKEN_FILE) || n == LOCK_FILE) {
                continue;
            }
            let owned = e.metadata().map(|m| m.uid() == uid()).unwrap_or(false);
            if ft.is_dir() && owned {
                walk(&e.path(), false, out);
            } else if owned {
                out.push(e.path());
            }
        }
    }
    let root = PathBuf::from(root_path(name).trim_end_matches('/'));
    if check_private_dir(&root).is_ok() {
        walk(&root, true, &mut out);
    }
    // A `--iox2-config` file inside its own root is the user's, not a leftover.
    if let Some(d) = DOMAIN.get() {
        out.retain(|p| std::fs::canonicalize(p).map_or(true, |c| c != d.file));
    }
    if let Ok(pre) = prefix(name) {
        if let Ok(rd) = std::fs::read_dir("/dev/shm") {
            for e in rd.flatten() {
                let ours = e.metadata().map(|m| m.uid() == uid()).unwrap_or(false);
                if ours && e.file_name().to_string_lossy().starts_with(&pre) {
                    out.push(e.path());
                }
            }
        }
    }
    out
}

/// Removes the deployment's leftover files once no node of it is alive: what
/// [`leftover_files`] lists (ours only, by name, links removed as links), then the empty
/// `nodes` and `services` directories. The deployment directory and its token stay. Returns what
/// was removed; does nothing while any node lives, and while any node is in a state the census
/// cannot read (inaccessible or undefined: it cannot be ruled out as live).
pub fn remove_if_idle(name: &str) -> Result<Vec<PathBuf>, DeploymentError> {
    // Exclusive against node creation ([`super::node`]): without it, a census that finds no
    // node, then a node created with its first files, then the walk below deleted those files
    // under a live process (a `monitor run` whose ports were gone before its first cycle,
    // while a short-lived `plant get` cleaned up).
    let _lock = lock(name, true);
    let census = scan_nodes(name, true)?;
    if !census.alive.is_empty() || census.other > 0 {
        return Ok(Vec::new());
    }
    let mut removed = Vec::new();
    for f in leftover_files(name) {
        if std::fs::remove_file(&f).is_ok() {
            removed.push(f);
        }
    }
    let root = root_path(name);
    for sub in ["nodes", "services"] {
        let _ = std::fs::remove_dir(format!("{root}{sub}"));
    }
    Ok(removed)
}

/// The deployment's lock file, in its root directory (not a leftover).
pub const LOCK_FILE: &str = "lock";

/// Holds the deployment's lock (`exclusive` for clean-up, shared for node creation) until the
/// returned file is dropped; None when it cannot be taken (the caller goes on unlocked: the
/// lock narrows a race, the directory's privacy is what keeps others out).
pub(crate) fn lock(name: &str, exclusive: bool) -> Option<std::fs::File> {
    let root = PathBuf::from(root_path(name).trim_end_matches('/'));
    check_private_dir(&root).ok()?;
    let f = std::fs::OpenOptions::new()
        .read(true)
        .write(true)
        .create(true)
        .mode(0o600)
        .custom_flags(libc::O_NOFOLLOW | libc::O_CLOEXEC)
        .open(root.join(LOCK_FILE))
        .ok()?;
    let op = if exclusive {
        libc::LOCK_EX
    } else {
        libc::LOCK_SH
    };
    use std::os::fd::AsRawFd;
    // SAFETY: flock on a descriptor this function owns; released when the file is closed.
    let r = unsafe { libc::flock(f.as_raw_fd(), op) };
    (r == 0).then_some(f)
}
