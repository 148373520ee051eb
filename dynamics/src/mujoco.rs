//! MuJoCo as a plant engine (the `mujoco` feature): an MJCF file, or a URDF through MuJoCo's own
//! URDF import, stepped by `mj_step`, with the truth M(q) from `mj_fullM` and N(q, q̇) from
//! `qfrc_bias − qfrc_passive`.
//!
//! What is MuJoCo's and what is ours:
//! - **MuJoCo's**: the model compiler (MJCF and URDF), the dynamics, the integrator the file names
//!   (its timestep split to divide 1 ms), joint limits, dry friction (`frictionloss`) and
//!   contacts as the file has them, and the truth M and N.
//! - **Ours**: which joints form the chain ([`prepare_mjcf`], by the same rule as a URDF's
//!   [`ChainSpec`]), the command applied as joint torque (`qfrc_applied`) with the file's
//!   actuators removed, the clipping at the actuators' force ranges, the sensors' noise, the
//!   timing and the wire (the plant process). The chain is also converted to a [`ChainSpec`] from
//!   MuJoCo's compiled model at its reference posture (bodies' frames, inertias, joint axes,
//!   armature, damping, frictionloss as Coulomb friction): that is what `plant describe` prints
//!   and what the controller's computed-torque baseline takes as its nominal model. Its M equals
//!   MuJoCo's to rounding (tests/tests/mujoco.rs).
//!
//! Joints off the chain (a gripper's fingers) are deleted from the model before it is compiled,
//! which welds their bodies at the reference posture; the tendons and equality constraints of a
//! model that loses joints go with them (they tie fingers). Free and ball joints on the chain,
//! and a free joint anywhere (a floating object, or a floating base), are refused.
//!
//! The library is the official `mujoco` wheel's `libmujoco.so` (clients/mujoco/install.sh),
//! linked dynamically; the version is checked at the first load.

use crate::chain::{Inertial, JointKind, Link};
use crate::model::{Matrix, Vector};
use crate::urdf::{Armature, ChainOptions, ChainSpec, JointInfo, LockedJoint, MergedBody};
use mujoco_rs::mujoco_c as ffi;
use nalgebra::{Matrix3, Quaternion, UnitQuaternion, Vector3};
use std::ffi::{CStr, CString};
use std::path::Path;
use std::ptr::NonNull;
use std::sync::atomic::{AtomicBool, AtomicU64, AtomicU8, Ordering};
use std::sync::Arc;

/// The MuJoCo version this build is linked for (the mujoco-rs binding's).
pub const VERSION: &str = "3.17.0";

/// Why a model cannot be run in MuJoCo.
#[derive(Debug, thiserror::Error)]
pub enum MjError {
    #[error("{path}: MuJoCo could not load it: {why}")]
    Load { path: String, why: String },
    #[error("libmujoco is version {got}; this build is linked for {VERSION} (run clients/mujoco/install.sh)")]
    Version { got: String },
    #[error("{0}")]
    Model(String),
}

fn model_err(s: impl Into<String>) -> MjError {
    MjError::Model(s.into())
}

/// An owned, compiled MuJoCo model.
pub struct Model(NonNull<ffi::mjModel>);
// SAFETY: an mjModel is plain memory owned by this handle; MuJoCo keeps no thread affinity.
unsafe impl Send for Model {}
unsafe impl Sync for Model {}

impl Drop for Model {
    fn drop(&mut self) {
        unsafe { ffi::mj_deleteModel(self.0.as_ptr()) }
    }
}

impl Clone for Model {
    fn clone(&self) -> Self {
        let p = unsafe { ffi::mj_copyModel(std::ptr::null_mut(), self.0.as_ptr()) };
        Model(NonNull::new(p).expect("mj_copyModel: out of memory"))
    }
}

impl Model {
    fn m(&self) -> &ffi::mjModel {
        unsafe { self.0.as_ref() }
    }
    fn m_mut(&mut self) -> &mut ffi::mjModel {
        unsafe { self.0.as_mut() }
    }
    fn ptr(&self) -> *const ffi::mjModel {
        self.0.as_ptr()
    }
    fn name(&self, obj: ffi::mjtObj, id: usize) -> String {
        let p = unsafe { ffi::mj_id2name(self.ptr(), obj as i32, id as i32) };
        if p.is_null() {
            String::new()
        } else {
            unsafe { CStr::from_ptr(p) }.to_string_lossy().into_owned()
        }
    }
}

/// Reads `n` items of a model or data array.
fn arr<'a, T>(p: *mut T, n: usize) -> &'a [T] {
    if n == 0 || p.is_null() {
        &[]
    } else {
        unsafe { std::slice::from_raw_parts(p, n) }
    }
}
fn arr_mut<'a, T>(p: *mut T, n: usize) -> &'a mut [T] {
    if n == 0 || p.is_null() {
        &mut []
    } else {
        unsafe { std::slice::from_raw_parts_mut(p, n) }
    }
}

/// An owned mjData of a model.
struct Data(NonNull<ffi::mjData>);
unsafe impl Send for Data {}
impl Drop for Data {
    fn drop(&mut self) {
        unsafe { ffi::mj_deleteData(self.0.as_ptr()) }
    }
}
impl Data {
    fn new(m: &Model) -> Self {
        let p = unsafe { ffi::mj_makeData(m.ptr()) };
        Data(NonNull::new(p).expect("mj_makeData: out of memory"))
    }
    fn d(&self) -> &ffi::mjData {
        unsafe { self.0.as_ref() }
    }
    fn ptr(&self) -> *mut ffi::mjData {
        self.0.as_ptr()
    }
}

fn check_version() -> Result<(), MjError> {
    let got = unsafe { CStr::from_ptr(ffi::mj_versionString()) }
        .to_string_lossy()
        .into_owned();
    if got == VERSION {
        Ok(())
    } else {
        Err(MjError::Version { got })
    }
}

/// An owned mjSpec (the parsed, editable model).
struct Spec(NonNull<ffi::mjSpec>);
impl Drop for Spec {
    fn drop(&mut self) {
        unsafe { ffi::mj_deleteSpec(self.0.as_ptr()) }
    }
}

fn errbuf() -> Vec<u8> {
    vec![0u8; 1024]
}
fn errtext(b: &[u8]) -> String {
    let end = b.iter().position(|&c| c == 0).unwrap_or(b.len());
    String::from_utf8_lossy(&b[..end]).trim().to_string()
}

impl Spec {
    fn parse_file(path: &Path) -> Result<Self, MjError> {
        let load = |why: String| MjError::Load {
            path: path.display().to_string(),
            why,
        };
        if !path.is_file() {
            return Err(load("no such file".into()));
        }
        let c = CString::new(path.to_string_lossy().as_bytes()).map_err(|e| load(e.to_string()))?;
        let mut err = errbuf();
        let p = unsafe {
            ffi::mj_parseXML(
                c.as_ptr(),
                std::ptr::null(),
                err.as_mut_ptr() as *mut _,
                err.len() as i32,
            )
        };
        NonNull::new(p).map(Spec).ok_or_else(|| load(errtext(&err)))
    }

    fn parse_text(text: &str, path: &Path) -> Result<Self, MjError> {
        let load = |why: String| MjError::Load {
            path: path.display().to_string(),
            why,
        };
        let c = CString::new(text).map_err(|e| load(e.to_string()))?;
        let mut err = errbuf();
        let p = unsafe {
            ffi::mj_parseXMLString(
                c.as_ptr(),
                std::ptr::null(),
                err.as_mut_ptr() as *mut _,
                err.len() as i32,
            )
        };
        NonNull::new(p).map(Spec).ok_or_else(|| load(errtext(&err)))
    }

    fn compile(&mut self, path: &Path) -> Result<Model, MjError> {
        let p = unsafe { ffi::mj_compile(self.0.as_ptr(), std::ptr::null()) };
        match NonNull::new(p) {
            Some(p) => Ok(Model(p)),
            None => {
                let why = unsafe { CStr::from_ptr(ffi::mjs_getError(self.0.as_ptr())) }
                    .to_string_lossy()
                    .into_owned();
                Err(MjError::Load {
                    path: path.display().to_string(),
                    why,
                })
            }
        }
    }

    /// Every element of a kind, in the spec's order.
    fn elements(&self, kind: ffi::mjtObj) -> Vec<*mut ffi::mjsElement> {
        let mut out = Vec::new();
        let mut e = unsafe { ffi::mjs_firstElement(self.0.as_ptr(), kind) };
        while !e.is_null() {
            out.push(e);
            e = unsafe { ffi::mjs_nextElement(self.0.as_ptr(), e) };
        }
        out
    }

    fn delete(&mut self, e: *mut ffi::mjsElement) -> Result<(), MjError> {
        match unsafe { ffi::mjs_delete(self.0.as_ptr(), e) } {
            0 => Ok(()),
            _ => Err(model_err("MuJoCo could not delete an element of the model")),
        }
    }

    /// Deletes every element of `kind`; returns how many.
    fn delete_all(&mut self, kind: ffi::mjtObj) -> Result<usize, MjError> {
        let v = self.elements(kind);
        for &e in &v {
            self.delete(e)?;
        }
        Ok(v.len())
    }
}

/// How the chain's joints sit in the compiled model, and what the engine needs to step it.
pub struct Prepared {
    model: Model,
    qpos_adr: Vec<usize>,
    dof_adr: Vec<usize>,
    /// MuJoCo's reference posture of each chain joint: q = qpos − qpos0.
    qpos0: Vec<f64>,
    /// The chain's last body, where a payload goes, and its joint's position in it.
    last_body: usize,
    last_joint_pos: Vector3<f64>,
    /// MuJoCo steps of one 1 ms period (the file's timestep if it divides 1 ms, else the
    /// largest one that does).
    pub substeps: u32,
    /// What the engine says at start-up and in `plant describe`.
    pub notes: Vec<String>,
    /// The file's integrator, by MuJoCo's name.
    pub integrator: &'static str,
    /// Whether the file's joint limits and contacts are in force (MJCF: as the file says; a
    /// URDF through MuJoCo: neither, as in the built-in plant).
    pub limits: bool,
    pub contacts: usize,
    from_urdf: bool,
}

impl std::fmt::Debug for Prepared {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("Prepared")
            .field("joints", &self.dof_adr.len())
            .field("substeps", &self.substeps)
            .field("integrator", &self.integrator)
            .finish()
    }
}

/// The MuJoCo name of an integrator.
fn integrator_name(i: i32) -> &'static str {
    match i {
        0 => "Euler",
        1 => "RK4",
        2 => "implicit",
        3 => "implicitfast",
        _ => "other",
    }
}

/// The largest timestep ≤ `ts` that divides the period, as (substeps, timestep).
pub fn split_period(ts: f64, period: f64) -> (u32, f64) {
    if !(ts.is_finite() && ts > 0.0) {
        return (1, period);
    }
    let n = (period / ts - 1e-9).ceil().clamp(1.0, 1000.0) as u32;
    (n, period / n as f64)
}

const PERIOD: f64 = protocol::PERIOD_S;

/// MuJoCo's warnings (an unstable simulation: "Nan, Inf or huge value in QACC", too many
/// contacts) are counted here instead of printed: MuJoCo's own handler prints from inside
/// `mj_step`, that is from the plant's 1 ms cycle, and appends to `MUJOCO_LOG.TXT` in whatever
/// folder the user ran from. The handler allocates nothing and takes no lock: it counts, and
/// keeps the first message in a fixed buffer. [`warnings`] reads them for the closing lines.
static WARNINGS: AtomicU64 = AtomicU64::new(0);
static FIRST_CLAIMED: AtomicBool = AtomicBool::new(false);
static FIRST_READY: AtomicBool = AtomicBool::new(false);
const FIRST_LEN: usize = 160;
static FIRST: [AtomicU8; FIRST_LEN] = [const { AtomicU8::new(0) }; FIRST_LEN];

unsafe extern "C" fn count_warning(msg: *const std::os::raw::c_char) {
    WARNINGS.fetch_add(1, Ordering::Relaxed);
    if msg.is_null() || FIRST_CLAIMED.swap(true, Ordering::AcqRel) {
        return;
    }
    // SAFETY: MuJoCo passes a NUL-terminated message; at most FIRST_LEN − 1 bytes are read.
    for (i, slot) in FIRST.iter().enumerate().take(FIRST_LEN - 1) {
        let b = unsafe { *msg.add(i) } as u8;
        slot.store(b, Ordering::Relaxed);
        if b == 0 {
            break;
        }
    }
    FIRST_READY.store(true, Ordering::Release);
}

/// Installs [`count_warning`] as MuJoCo's warning handler, once per process.
fn count_warnings_instead_of_printing() {
    static ONCE: std::sync::Once = std::sync::Once::new();
    // SAFETY: a process-wide function pointer MuJoCo reads when it warns; set once, before any
    // simulation of this process steps.
    ONCE.call_once(|| unsafe { ffi::mju_user_warning = Some(count_warning) });
}

/// How many warnings MuJoCo gave in this process, and the first one's text.
pub fn warnings() -> (u64, Option<String>) {
    let n = WARNINGS.load(Ordering::Relaxed);
    let first = FIRST_READY.load(Ordering::Acquire).then(|| {
        let bytes: Vec<u8> = FIRST
            .iter()
            .map(|b| b.load(Ordering::Relaxed))
            .take_while(|b| *b != 0)
            .collect();
        String::from_utf8_lossy(&bytes).trim().to_string()
    });
    (n, first)
}

/// The closing line of a process whose MuJoCo warned, or None.
pub fn warnings_line(who: &str) -> Option<String> {
    match warnings() {
        (0, _) => None,
        (n, first) => Some(format!(
            "{who}: MuJoCo warned {n} time{}, the first: {} (the report's tracking says what it did to the run)",
            if n == 1 { "" } else { "s" },
            first.as_deref().unwrap_or("(no text)")
        )),
    }
}

struct Tree {
    parent: Vec<usize>,
    /// The first joint of each body (None: welded to its parent).
    joint: Vec<Option<usize>>,
    children: Vec<Vec<usize>>,
}

fn tree_of(m: &Model) -> Result<Tree, MjError> {
    let mm = m.m();
    let nb = mm.nbody as usize;
    let parent: Vec<usize> = arr(mm.body_parentid, nb)
        .iter()
        .map(|&p| p as usize)
        .collect();
    let jntnum = arr(mm.body_jntnum, nb);
    let jntadr = arr(mm.body_jntadr, nb);
    let jtype = arr(mm.jnt_type, mm.njnt as usize);
    let mut joint = vec![None; nb];
    for b in 1..nb {
        let n = jntnum[b] as usize;
        for k in 0..n {
            let j = jntadr[b] as usize + k;
            if jtype[j] == ffi::mjtJoint::mjJNT_FREE as i32 {
                return Err(model_err(format!(
                    "body {:?} has a free joint: the plant simulates an arm on a fixed base (remove the free joint, or the floating object)",
                    m.name(ffi::mjtObj::mjOBJ_BODY, b)
                )));
            }
        }
        if n >= 1 {
            joint[b] = Some(jntadr[b] as usize);
        }
    }
    let mut children = vec![Vec::new(); nb];
    for b in 1..nb {
        children[parent[b]].push(b);
    }
    Ok(Tree {
        parent,
        joint,
        children,
    })
}

/// Whether body `b` or anything below it has a joint.
fn is_moving(t: &Tree, b: usize) -> bool {
    t.joint[b].is_some() || t.children[b].iter().any(|&c| is_moving(t, c))
}

/// The bodies from the world to the tip, world excluded.
fn chain_path(m: &Model, t: &Tree, tip: Option<&str>) -> Result<Vec<usize>, MjError> {
    let nb = t.parent.len();
    let end = match tip {
        Some(name) => (1..nb)
            .find(|&b| m.name(ffi::mjtObj::mjOBJ_BODY, b) == name)
            .ok_or_else(|| {
                let known: Vec<String> = (1..nb)
                    .map(|b| m.name(ffi::mjtObj::mjOBJ_BODY, b))
                    .collect();
                model_err(format!(
                    "tip {name:?} is not a body of the file (bodies: {})",
                    known.join(", ")
                ))
            })?,
        None => {
            // Walk while exactly one child subtree moves; stop at the last moving joint.
            let (mut b, mut last) = (0usize, 0usize);
            loop {
                let moving: Vec<usize> = t.children[b]
                    .iter()
                    .copied()
                    .filter(|&c| is_moving(t, c))
                    .collect();
                if moving.len() != 1 {
                    break;
                }
                b = moving[0];
                if t.joint[b].is_some() {
                    last = b;
                }
            }
            last
        }
    };
    let mut path = Vec::new();
    let mut b = end;
    while b != 0 {
        path.push(b);
        b = t.parent[b];
    }
    path.reverse();
    Ok(path)
}

/// Reads an MJCF file (or, with `urdf`, a URDF through MuJoCo's import) into the chain and
/// the engine's prepared model.
pub fn prepare_mjcf(path: &Path, opts: &ChainOptions) -> Result<(ChainSpec, Prepared), MjError> {
    check_version()?;
    let mut spec = Spec::parse_file(path)?;
    let full = spec.compile(path)?;
    build(path, spec, full, opts, None)
}

/// A URDF in MuJoCo, reduced to the chain the built-in engine reduces it to (`chain`, by joint
/// name): its visuals and collisions stripped (no contacts, as in the built-in plant), joint
/// limits off, RK4, and the chain's armature, damping and friction written into the model.
pub fn prepare_urdf(
    path: &Path,
    chain: &ChainSpec,
    gravity: [f64; 3],
) -> Result<Prepared, MjError> {
    check_version()?;
    if let Some(l) = chain.locked.iter().find(|l| l.value != 0.0) {
        return Err(model_err(format!(
            "joint {:?} is locked at {} ({}): in MuJoCo a joint off the chain is welded at 0; lock it at 0 or use the built-in engine",
            l.name, l.value, l.how
        )));
    }
    let text = std::fs::read_to_string(path).map_err(|e| MjError::Load {
        path: path.display().to_string(),
        why: e.to_string(),
    })?;
    let text = urdf_for_mujoco(&text);
    let mut spec = Spec::parse_text(&text, path)?;
    let full = spec.compile(path)?;
    let opts = ChainOptions::default();
    let (_, mut prep) = build(path, spec, full, &opts, Some(chain))?;
    // The chain's own values (scaled, armature chosen) in force, by chain order.
    let m = prep.model.m_mut();
    for (i, l) in chain.links.iter().enumerate() {
        let d = prep.dof_adr[i];
        arr_mut(m.dof_armature, m.nv as usize)[d] = l.armature;
        arr_mut(m.dof_damping, m.nv as usize)[d] = l.damping;
        arr_mut(m.dof_frictionloss, m.nv as usize)[d] = l.friction;
    }
    m.opt.gravity = gravity;
    m.opt.integrator = ffi::mjtIntegrator::mjINT_RK4 as i32;
    m.opt.disableflags |=
        ffi::mjtDisableBit::mjDSBL_LIMIT as i32 | ffi::mjtDisableBit::mjDSBL_CONTACT as i32;
    prep.integrator = "RK4";
    prep.limits = false;
    prep.contacts = 0;
    prep.from_urdf = true;
    // The period's split is the built-in plant's (MjSim::new takes it), not a file timestep.
    prep.notes.retain(|n| !n.contains("timestep"));
    Ok(prep)
}

/// URDF text without visuals and collisions (meshes are not needed for dynamics, and MuJoCo
/// would try to load them), with MuJoCo's compiler told to keep the file's inertias as given.
fn urdf_for_mujoco(text: &str) -> String {
    let mut out = strip_elements(text, "visual");
    out = strip_elements(&out, "collision");
    if let Some(i) = out.find("<robot") {
        if let Some(j) = out[i..].find('>') {
            let at = i + j + 1;
            out.insert_str(
                at,
                "<mujoco><compiler discardvisual=\"true\" balanceinertia=\"false\" fusestatic=\"false\"/></mujoco>",
            );
        }
    }
    out
}

fn strip_elements(text: &str, tag: &str) -> String {
    let (open, close) = (format!("<{tag}"), format!("</{tag}>"));
    let mut out = String::with_capacity(text.len());
    let mut rest = text;
    while let Some(i) = rest.find(&open) {
        // `<visual>` or `<visual ...>`, not `<visualization>`.
        let after = rest[i + open.len()..].chars().next();
        if !matches!(
            after,
            Some('>') | Some(' ') | Some('\n') | Some('\t') | Some('/') | Some('\r')
        ) {
            out.push_str(&rest[..i + open.len()]);
            rest = &rest[i + open.len()..];
            continue;
        }
        out.push_str(&rest[..i]);
        let tail = &rest[i..];
        let self_closing = tail
            .find('>')
            .map(|g| tail[..g].ends_with('/'))
            .unwrap_or(false);
        rest = if self_closing {
            &tail[tail.find('>').unwrap() + 1..]
        } else {
            match tail.find(&close) {
                Some(c) => &tail[c + close.len()..],
                None => "",
            }
        };
    }
    out.push_str(rest);
    out
}

fn build(
    path: &Path,
    mut spec: Spec,
    full: Model,
    opts: &ChainOptions,
    want: Option<&ChainSpec>,
) -> Result<(ChainSpec, Prepared), MjError> {
    let chain_joints = chain_joints_of(&full, opts, want)?;
    check_locks(&full, opts)?;
    let n = chain_joints.len();
    if n == 0 {
        return Err(model_err("the chain has no moving joint"));
    }
    if n > protocol::MAX_JOINTS {
        return Err(model_err(format!(
            "the chain has {n} moving joints; at most {} are supported (lock some with `lock`, or pick a nearer `tip`)",
            protocol::MAX_JOINTS
        )));
    }
    let mut notes = Vec::new();
    let effort = efforts_of(&full, &chain_joints, &mut notes);
    let keep: Vec<String> = chain_joints
        .iter()
        .map(|&j| full.name(ffi::mjtObj::mjOBJ_JOINT, j))
        .collect();
    let locked = weld_off_chain(&mut spec, &full, &chain_joints, opts, &mut notes)?;
    drop(full);
    let mut model = spec.compile(path)?;
    let (chain, prep) = finish(path, &mut model, opts, &keep, &effort, locked, notes)?;
    Ok((chain, Prepared { model, ..prep }))
}

/// The chain's joints in the full model: by name for a URDF (the built-in reduction decided
/// it), else by the tree rule along the path to the tip (one hinge or slide joint per body,
/// the locked ones left out).
fn chain_joints_of(
    full: &Model,
    opts: &ChainOptions,
    want: Option<&ChainSpec>,
) -> Result<Vec<usize>, MjError> {
    let t = tree_of(full)?;
    let fm = full.m();
    let njnt = fm.njnt as usize;
    let jtype = arr(fm.jnt_type, njnt);
    let jname = |j: usize| full.name(ffi::mjtObj::mjOBJ_JOINT, j);
    if let Some(c) = want {
        return c
            .joint_names
            .iter()
            .map(|n| {
                (0..njnt)
                    .find(|&j| &jname(j) == n)
                    .ok_or_else(|| model_err(format!("MuJoCo's import has no joint {n:?}")))
            })
            .collect();
    }
    let path_bodies = chain_path(full, &t, opts.tip.as_deref())?;
    let mut v = Vec::new();
    for &b in &path_bodies {
        let n = arr(fm.body_jntnum, fm.nbody as usize)[b] as usize;
        let bname = full.name(ffi::mjtObj::mjOBJ_BODY, b);
        if n > 1 {
            return Err(model_err(format!(
                "body {bname:?} on the chain has {n} joints: the chain takes one joint per body"
            )));
        }
        if let Some(j) = t.joint[b] {
            if jtype[j] == ffi::mjtJoint::mjJNT_BALL as i32 {
                return Err(model_err(format!(
                    "joint {:?} of body {bname:?} on the chain is a ball joint: only hinge and slide joints can move in the chain",
                    jname(j)
                )));
            }
            if !opts.lock.contains_key(&jname(j)) {
                v.push(j);
            }
        }
    }
    Ok(v)
}

/// Every `lock` names a joint of the file and locks it at its reference posture (0).
fn check_locks(full: &Model, opts: &ChainOptions) -> Result<(), MjError> {
    let njnt = full.m().njnt as usize;
    let jname = |j: usize| full.name(ffi::mjtObj::mjOBJ_JOINT, j);
    for (name, &value) in &opts.lock {
        if !(0..njnt).any(|j| &jname(j) == name) {
            let known: Vec<String> = (0..njnt).map(jname).collect();
            return Err(model_err(format!(
                "lock {name:?}: no joint of that name in the file (joints: {})",
                known.join(", ")
            )));
        }
        if value != 0.0 {
            return Err(model_err(format!(
                "lock {name:?} = {value}: an MJCF joint is locked at its reference posture (0)"
            )));
        }
    }
    Ok(())
}

/// Each chain joint's force limit (its actuatorfrcrange, else its actuator's forcerange times
/// the gear; ∞ without either), with a note on the actuators the plant removes.
fn efforts_of(full: &Model, chain_joints: &[usize], notes: &mut Vec<String>) -> Vec<f64> {
    let fm = full.m();
    let njnt = fm.njnt as usize;
    let mut effort = vec![f64::INFINITY; chain_joints.len()];
    let limited = arr(fm.jnt_actfrclimited, njnt);
    let frc = arr(fm.jnt_actfrcrange, 2 * njnt);
    let nu = fm.nu as usize;
    let (trntype, trnid, gear) = (
        arr(fm.actuator_trntype, nu),
        arr(fm.actuator_trnid, 2 * nu),
        arr(fm.actuator_gear, 6 * nu),
    );
    let (flim, frange) = (
        arr(fm.actuator_forcelimited, nu),
        arr(fm.actuator_forcerange, 2 * nu),
    );
    for (i, &j) in chain_joints.iter().enumerate() {
        if limited[j] {
            effort[i] = (-frc[2 * j]).min(frc[2 * j + 1]).abs();
        } else if let Some(a) = (0..nu)
            .find(|&a| trntype[a] == ffi::mjtTrn::mjTRN_JOINT as i32 && trnid[2 * a] as usize == j)
        {
            if flim[a] {
                effort[i] = (-frange[2 * a]).min(frange[2 * a + 1]).abs() * gear[6 * a].abs();
            }
        }
    }
    if nu > 0 {
        notes.push(format!(
            "torque control: the file's {nu} actuator(s) are removed; the command is applied as joint torque, clipped at each joint's actuatorfrcrange or its actuator's forcerange"
        ));
    }
    effort
}

/// The edit: actuators, sensors and keyframes go; joints off the chain are deleted (welded at
/// their reference posture), and with them tendons and equality constraints.
fn weld_off_chain(
    spec: &mut Spec,
    full: &Model,
    chain_joints: &[usize],
    opts: &ChainOptions,
    notes: &mut Vec<String>,
) -> Result<Vec<LockedJoint>, MjError> {
    let njnt = full.m().njnt as usize;
    let jtype = arr(full.m().jnt_type, njnt);
    let jname = |j: usize| full.name(ffi::mjtObj::mjOBJ_JOINT, j);
    spec.delete_all(ffi::mjtObj::mjOBJ_ACTUATOR)?;
    spec.delete_all(ffi::mjtObj::mjOBJ_SENSOR)?;
    spec.delete_all(ffi::mjtObj::mjOBJ_KEY)?;
    let joints = spec.elements(ffi::mjtObj::mjOBJ_JOINT);
    if joints.len() != njnt {
        return Err(model_err(
            "the parsed and the compiled model disagree on the joints",
        ));
    }
    let mut locked = Vec::new();
    for (j, &e) in joints.iter().enumerate() {
        if !chain_joints.contains(&j) {
            locked.push(LockedJoint {
                name: jname(j),
                urdf_type: mj_type(jtype[j]).into(),
                value: 0.0,
                how: if opts.lock.contains_key(&jname(j)) {
                    "lock".into()
                } else {
                    "off the chain".into()
                },
            });
            spec.delete(e)?;
        }
    }
    if !locked.is_empty() {
        let te = spec.delete_all(ffi::mjtObj::mjOBJ_TENDON)?;
        let eq = spec.delete_all(ffi::mjtObj::mjOBJ_EQUALITY)?;
        notes.push(format!(
            "{} joint(s) off the chain welded at their reference posture{}",
            locked.len(),
            if te + eq > 0 {
                format!("; {te} tendon(s) and {eq} equality constraint(s) removed with them")
            } else {
                String::new()
            }
        ));
    }
    Ok(locked)
}

fn mj_type(t: i32) -> &'static str {
    match t {
        0 => "free",
        1 => "ball",
        2 => "slide",
        _ => "hinge",
    }
}

fn finish(
    path: &Path,
    model: &mut Model,
    opts: &ChainOptions,
    keep: &[String],
    effort: &[f64],
    locked: Vec<LockedJoint>,
    mut notes: Vec<String>,
) -> Result<(ChainSpec, Prepared), MjError> {
    let n = keep.len();
    let mm = model.m();
    if mm.nq as usize != n || mm.nv as usize != n {
        return Err(model_err(format!(
            "the reduced model has nq = {}, nv = {}; the chain has {n} joints",
            mm.nq, mm.nv
        )));
    }
    let njnt = mm.njnt as usize;
    // Every joint left is a chain joint, compiled in tree order, which is the chain's order
    // along its path (names are checked where the file gives them; unnamed joints are allowed).
    let js: Vec<usize> = (0..njnt).collect();
    for (j, k) in js.iter().zip(keep) {
        let got = model.name(ffi::mjtObj::mjOBJ_JOINT, *j);
        if got != *k {
            return Err(model_err(format!(
                "the reduced model's joint {} is {got:?}, the chain's {k:?}",
                j + 1
            )));
        }
    }
    let scale = opts.mass_scale.unwrap_or(1.0);
    scale_for_torque_control(model, opts, &js, scale)?;
    let substeps = split_timestep(model, &mut notes);
    chain_of(
        path, model, keep, effort, locked, notes, &js, scale, substeps,
    )
}

/// Scales masses, inertias, damping, friction loss and stiffness by `scale`, sets the armature
/// the options ask for, and turns the actuators and the auto-reset off: torque control.
fn scale_for_torque_control(
    model: &mut Model,
    opts: &ChainOptions,
    js: &[usize],
    scale: f64,
) -> Result<(), MjError> {
    let (n, njnt) = (js.len(), model.m().njnt as usize);
    {
        let m = model.m_mut();
        let nb = m.nbody as usize;
        for v in arr_mut(m.body_mass, nb) {
            *v *= scale;
        }
        for v in arr_mut(m.body_inertia, 3 * nb) {
            *v *= scale;
        }
        let nv = m.nv as usize;
        let arm = arr_mut(m.dof_armature, nv);
        for (i, &j) in js.iter().enumerate() {
            let d = arr(m.jnt_dofadr, njnt)[j] as usize;
            match &opts.armature {
                Armature::None => arm[d] *= scale,
                Armature::All(a) => arm[d] = *a,
                Armature::PerJoint(v) => {
                    let a = *v.get(i).ok_or_else(|| {
                        model_err(format!("armature: {} values for {n} joints", v.len()))
                    })?;
                    arm[d] = a;
                }
            }
        }
        for v in arr_mut(m.dof_damping, nv) {
            *v *= scale;
        }
        for v in arr_mut(m.dof_frictionloss, nv) {
            *v *= scale;
        }
        for v in arr_mut(m.jnt_stiffness, njnt) {
            *v *= scale;
        }
        // Torque control: whatever actuators remain (none) are off. No silent reset to the
        // reference posture on a bad acceleration: the plant freezes a blown-up state itself.
        m.opt.disableflags |= ffi::mjtDisableBit::mjDSBL_ACTUATION as i32
            | ffi::mjtDisableBit::mjDSBL_AUTORESET as i32;
    }
    Ok(())
}

/// Splits the file's timestep to divide 1 ms, with a note where it had to; returns the steps
/// a period.
fn split_timestep(model: &mut Model, notes: &mut Vec<String>) -> u32 {
    let (substeps, ts) = split_period(model.m().opt.timestep, PERIOD);
    let file_ts = model.m().opt.timestep;
    model.m_mut().opt.timestep = ts;
    if (ts - file_ts).abs() > 1e-15 {
        notes.push(format!(
            "the file's timestep {file_ts} s does not divide 1 ms: {substeps} step(s) of {:.4} ms a period",
            ts * 1e3
        ));
    }
    substeps
}

/// The chain the compiled model is at its reference posture: each chain joint's frame, the
/// inertials of the bodies it carries merged into its link, the joints' limits, damping,
/// friction loss and armature, and what the plant steps (addresses, substeps, notes).
#[allow(clippy::too_many_arguments)]
fn chain_of(
    path: &Path,
    model: &mut Model,
    keep: &[String],
    effort: &[f64],
    locked: Vec<LockedJoint>,
    notes: Vec<String>,
    js: &[usize],
    scale: f64,
    substeps: u32,
) -> Result<(ChainSpec, Prepared), MjError> {
    let (n, njnt) = (js.len(), model.m().njnt as usize);
    let data = Data::new(model);
    let mm = model.m();
    let d = data.d();
    // The reference posture's frames.
    unsafe {
        std::ptr::copy_nonoverlapping(mm.qpos0, d.qpos, n);
        ffi::mj_kinematics(model.ptr(), data.ptr());
    }
    let nb = mm.nbody as usize;
    let m3 = |p: *mut f64, i: usize| Matrix3::from_row_slice(&arr(p, 9 * nb)[9 * i..9 * i + 9]);
    let jbody = arr(mm.jnt_bodyid, njnt);
    let chain_bodies: Vec<usize> = js.iter().map(|&j| jbody[j] as usize).collect();
    let jtype = arr(mm.jnt_type, njnt);
    let (jrange, jlim) = (arr(mm.jnt_range, 2 * njnt), arr(mm.jnt_limited, njnt));
    let (qpos0, qadr, dadr) = (
        arr(mm.qpos0, n),
        arr(mm.jnt_qposadr, njnt),
        arr(mm.jnt_dofadr, njnt),
    );
    let (arm, damp, fl) = (
        arr(mm.dof_armature, n),
        arr(mm.dof_damping, n),
        arr(mm.dof_frictionloss, n),
    );
    let stiff = arr(mm.jnt_stiffness, njnt);
    let mut frames: Vec<(Matrix3<f64>, Vector3<f64>)> = Vec::with_capacity(n);
    for (i, &j) in js.iter().enumerate() {
        let b = chain_bodies[i];
        frames.push((
            m3(d.xmat, b),
            Vector3::from_column_slice(&arr(d.xanchor, 3 * njnt)[3 * j..3 * j + 3]),
        ));
    }
    let (bodies, mut body_names, base_mass) = link_inertials(model, d, &chain_bodies, &frames);
    let mut links = Vec::with_capacity(n);
    let mut joints = Vec::with_capacity(n);
    let mut warnings = Vec::new();
    for (i, &j) in js.iter().enumerate() {
        let (r, o) = frames[i];
        let (rp, op) = if i == 0 {
            (Matrix3::identity(), Vector3::zeros())
        } else {
            frames[i - 1]
        };
        let axis =
            r.transpose() * Vector3::from_column_slice(&arr(d.xaxis, 3 * njnt)[3 * j..3 * j + 3]);
        let kind = if jtype[j] == ffi::mjtJoint::mjJNT_SLIDE as i32 {
            JointKind::Prismatic
        } else {
            JointKind::Revolute
        };
        let q0 = qpos0[qadr[j] as usize];
        let (lower, upper) = if jlim[j] {
            (jrange[2 * j] - q0, jrange[2 * j + 1] - q0)
        } else {
            (f64::NEG_INFINITY, f64::INFINITY)
        };
        let dof = dadr[j] as usize;
        let eff = effort[i] * scale;
        links.push(Link {
            kind,
            rot: rp.transpose() * r,
            pos: rp.transpose() * (o - op),
            axis: axis.normalize(),
            body: bodies[i],
            damping: damp[dof],
            friction: fl[dof],
            armature: arm[dof],
            effort: eff,
            lower,
            upper,
        });
        if stiff[j] != 0.0 {
            warnings.push(format!(
                "joint {:?} has a spring (stiffness {}): MuJoCo's N includes it, the chain's model does not",
                keep[i], stiff[j]
            ));
        }
        joints.push(JointInfo {
            name: keep[i].clone(),
            urdf_type: mj_type(jtype[j]).into(),
            kind,
            axis: [axis[0], axis[1], axis[2]],
            lower: lower.is_finite().then_some(lower),
            upper: upper.is_finite().then_some(upper),
            velocity: None,
            effort: eff.is_finite().then_some(eff),
            damping: damp[dof],
            friction: fl[dof],
            armature: arm[dof],
            child: body_names[i + 1].first().cloned().unwrap_or_default(),
        });
    }
    let chain_parts = ChainParts {
        joints,
        links,
        warnings,
        locked,
        bodies: merged_bodies(keep, &bodies, &mut body_names, base_mass),
    };
    let out = assemble(path, model, keep, js, chain_parts, notes, substeps);
    drop(data);
    Ok(out)
}

/// The inertial of each chain link at the reference posture (in its joint's frame): every body
/// a link carries merged into it; the bodies' names per link (the base first); the base's mass.
fn link_inertials(
    model: &Model,
    d: &ffi::mjData,
    chain_bodies: &[usize],
    frames: &[(Matrix3<f64>, Vector3<f64>)],
) -> (Vec<Inertial>, Vec<Vec<String>>, f64) {
    let mm = model.m();
    let (n, nb, njnt) = (chain_bodies.len(), mm.nbody as usize, mm.njnt as usize);
    let v3 = |p: *mut f64, i: usize| {
        Vector3::from_column_slice(&arr(p, 3 * nb.max(njnt))[3 * i..3 * i + 3])
    };
    let m3 = |p: *mut f64, i: usize| Matrix3::from_row_slice(&arr(p, 9 * nb)[9 * i..9 * i + 9]);
    let parent = arr(mm.body_parentid, nb);
    // Each body's chain link: its nearest ancestor-or-self on the chain (None: the base).
    let owner = |mut b: usize| -> Option<usize> {
        while b != 0 {
            if let Some(i) = chain_bodies.iter().position(|&c| c == b) {
                return Some(i);
            }
            b = parent[b] as usize;
        }
        None
    };
    let bmass = arr(mm.body_mass, nb);
    let binertia = arr(mm.body_inertia, 3 * nb);
    let mut bodies = vec![Inertial::ZERO; n];
    let mut body_names: Vec<Vec<String>> = vec![Vec::new(); n + 1];
    let mut base_mass = 0.0;
    for b in 1..nb {
        let name = model.name(ffi::mjtObj::mjOBJ_BODY, b);
        match owner(b) {
            None => {
                base_mass += bmass[b];
                body_names[0].push(name);
            }
            Some(i) => {
                let (r, o) = frames[i];
                let ri = m3(d.ximat, b);
                let ig =
                    ri * Matrix3::from_diagonal(&Vector3::from_column_slice(
                        &binertia[3 * b..3 * b + 3],
                    )) * ri.transpose();
                let part = Inertial {
                    mass: bmass[b],
                    com: r.transpose() * (v3(d.xipos, b) - o),
                    inertia: r.transpose() * ig * r,
                };
                bodies[i] = bodies[i].merged(&part, &Matrix3::identity(), &Vector3::zeros());
                if b == chain_bodies[i] {
                    body_names[i + 1].insert(0, name);
                } else {
                    body_names[i + 1].push(name);
                }
            }
        }
    }
    (bodies, body_names, base_mass)
}

/// The merged bodies of the chain's description: the base's, then each joint's.
fn merged_bodies(
    keep: &[String],
    bodies: &[Inertial],
    body_names: &mut [Vec<String>],
    base_mass: f64,
) -> Vec<MergedBody> {
    let n = keep.len();
    let mut merged = vec![MergedBody {
        joint: None,
        links: std::mem::take(&mut body_names[0]),
        mass_kg: base_mass,
    }];
    for i in 0..n {
        merged.push(MergedBody {
            joint: Some(keep[i].clone()),
            links: std::mem::take(&mut body_names[i + 1]),
            mass_kg: bodies[i].mass,
        });
    }
    merged
}

/// What [`chain_of`] read, for [`assemble`].
struct ChainParts {
    joints: Vec<JointInfo>,
    links: Vec<Link>,
    warnings: Vec<String>,
    locked: Vec<LockedJoint>,
    bodies: Vec<MergedBody>,
}

/// The chain's description and what the plant steps: addresses, substeps, notes, the
/// integrator, limits and contacts.
fn assemble(
    path: &Path,
    model: &Model,
    keep: &[String],
    js: &[usize],
    parts: ChainParts,
    notes: Vec<String>,
    substeps: u32,
) -> (ChainSpec, Prepared) {
    let mm = model.m();
    let (n, njnt) = (js.len(), mm.njnt as usize);
    let jbody = arr(mm.jnt_bodyid, njnt);
    let chain_bodies: Vec<usize> = js.iter().map(|&j| jbody[j] as usize).collect();
    let (qpos0, qadr, dadr) = (
        arr(mm.qpos0, n),
        arr(mm.jnt_qposadr, njnt),
        arr(mm.jnt_dofadr, njnt),
    );
    let ChainParts {
        joints,
        links,
        warnings,
        locked,
        bodies: merged,
    } = parts;
    let last_body = chain_bodies[n - 1];
    let last_joint_pos =
        Vector3::from_column_slice(&arr(mm.jnt_pos, 3 * njnt)[3 * js[n - 1]..3 * js[n - 1] + 3]);
    let ngeom = mm.ngeom as usize;
    let (ct, ca) = (arr(mm.geom_contype, ngeom), arr(mm.geom_conaffinity, ngeom));
    let contacts = (0..ngeom).filter(|&g| ct[g] != 0 || ca[g] != 0).count();
    let name = path
        .file_stem()
        .map(|s| s.to_string_lossy().into_owned())
        .unwrap_or_default();
    let chain = ChainSpec {
        name,
        joint_names: keep.to_vec(),
        joints,
        links,
        locked,
        bodies: merged,
        root: "world".into(),
        tip: model.name(ffi::mjtObj::mjOBJ_BODY, last_body),
        warnings,
    };
    let prep = Prepared {
        model: model.clone(),
        qpos_adr: js.iter().map(|&j| qadr[j] as usize).collect(),
        dof_adr: js.iter().map(|&j| dadr[j] as usize).collect(),
        qpos0: js.iter().map(|&j| qpos0[qadr[j] as usize]).collect(),
        last_body,
        last_joint_pos,
        substeps,
        notes,
        integrator: integrator_name(mm.opt.integrator),
        limits: mm.opt.disableflags & ffi::mjtDisableBit::mjDSBL_LIMIT as i32 == 0,
        contacts,
        from_urdf: false,
    };
    (chain, prep)
}

impl Prepared {
    /// Sets gravity in the world frame, m/s² (the scenario's `gravity` over the file's).
    pub fn set_gravity(&mut self, g: [f64; 3]) {
        self.model.m_mut().opt.gravity = g;
    }
    /// Whether this is a URDF through MuJoCo's import (RK4 at the built-in plant's substeps)
    /// rather than an MJCF file (its own integrator and timestep).
    pub fn from_urdf(&self) -> bool {
        self.from_urdf
    }
    /// Gravity in the world frame, m/s².
    pub fn gravity(&self) -> [f64; 3] {
        self.model.m().opt.gravity
    }
    pub fn timestep(&self) -> f64 {
        self.model.m().opt.timestep
    }
}

/// One arm stepped by MuJoCo: its own copy of the model (payloads change it) and its data.
pub struct MjSim<const N: usize> {
    prep: Arc<Prepared>,
    // Declared before `model`: dropped first.
    data: Data,
    model: Model,
    /// The last body's own mass properties (body frame: mass, ipos, iquat, inertia).
    own: (f64, [f64; 3], [f64; 4], [f64; 3]),
    substeps: u32,
    full_m: [f64; 64],
    m: Matrix<N>,
    n: Vector<N>,
}

impl<const N: usize> std::fmt::Debug for MjSim<N> {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("MjSim").field("prep", &self.prep).finish()
    }
}

impl<const N: usize> Clone for MjSim<N> {
    fn clone(&self) -> Self {
        let model = self.model.clone();
        let data = Data::new(&model);
        unsafe { ffi::mj_copyData(data.ptr(), model.ptr(), self.data.ptr()) };
        Self {
            prep: self.prep.clone(),
            data,
            model,
            own: self.own,
            substeps: self.substeps,
            full_m: self.full_m,
            m: self.m,
            n: self.n,
        }
    }
}

impl<const N: usize> MjSim<N> {
    /// The engine at (q0, q̇0), stepping each 1 ms in `substeps` steps (0: the prepared split).
    pub fn new(prep: &Arc<Prepared>, q0: &Vector<N>, qd0: &Vector<N>, substeps: u32) -> Self {
        assert_eq!(prep.dof_adr.len(), N, "MjSim: joint count");
        count_warnings_instead_of_printing();
        let mut model = prep.model.clone();
        let substeps = if substeps == 0 {
            prep.substeps
        } else {
            substeps
        };
        model.m_mut().opt.timestep = PERIOD / substeps as f64;
        let data = Data::new(&model);
        let b = prep.last_body;
        let mm = model.m();
        let nb = mm.nbody as usize;
        let g3 = |p: *mut f64| -> [f64; 3] { arr(p, 3 * nb)[3 * b..3 * b + 3].try_into().unwrap() };
        let own = (
            arr(mm.body_mass, nb)[b],
            g3(mm.body_ipos),
            arr(mm.body_iquat, 4 * nb)[4 * b..4 * b + 4]
                .try_into()
                .unwrap(),
            g3(mm.body_inertia),
        );
        let mut s = Self {
            prep: prep.clone(),
            data,
            model,
            own,
            substeps,
            full_m: [0.0; 64],
            m: Matrix::<N>::zeros(),
            n: Vector::<N>::zeros(),
        };
        s.set_state(q0, qd0);
        s
    }

    pub fn substeps(&self) -> u32 {
        self.substeps
    }

    /// Puts the arm at (q, q̇) and evaluates M and N there.
    pub fn set_state(&mut self, q: &Vector<N>, qd: &Vector<N>) {
        let d = self.data.d();
        let (qpos, qvel) = (arr_mut(d.qpos, N), arr_mut(d.qvel, N));
        for i in 0..N {
            qpos[self.prep.qpos_adr[i]] = q[i] + self.prep.qpos0[i];
            qvel[self.prep.dof_adr[i]] = qd[i];
        }
        for v in arr_mut(d.qfrc_applied, N) {
            *v = 0.0;
        }
        self.evaluate();
    }

    /// `mj_forward` at the current state, then M and N read out.
    fn evaluate(&mut self) {
        unsafe {
            ffi::mj_forward(self.model.ptr(), self.data.ptr());
            ffi::mj_fullM(self.model.ptr(), self.data.ptr(), self.full_m.as_mut_ptr());
        }
        let d = self.data.d();
        let (bias, passive) = (arr(d.qfrc_bias, N), arr(d.qfrc_passive, N));
        for i in 0..N {
            let di = self.prep.dof_adr[i];
            self.n[i] = bias[di] - passive[di];
            for k in 0..N {
                self.m[(i, k)] = self.full_m[di * N + self.prep.dof_adr[k]];
            }
        }
    }

    /// Applies `tau` (joint torque, already clipped) over one period; returns (q, q̇) at its end
    /// and evaluates M and N there.
    pub fn step(&mut self, tau: &Vector<N>) -> (Vector<N>, Vector<N>) {
        {
            let d = self.data.d();
            let f = arr_mut(d.qfrc_applied, N);
            for i in 0..N {
                f[self.prep.dof_adr[i]] = tau[i];
            }
        }
        for _ in 0..self.substeps {
            unsafe { ffi::mj_step(self.model.ptr(), self.data.ptr()) };
        }
        self.evaluate();
        self.state()
    }

    /// (q, q̇) now.
    pub fn state(&self) -> (Vector<N>, Vector<N>) {
        let d = self.data.d();
        let (qpos, qvel) = (arr(d.qpos, N), arr(d.qvel, N));
        (
            Vector::<N>::from_fn(|i, _| qpos[self.prep.qpos_adr[i]] - self.prep.qpos0[i]),
            Vector::<N>::from_fn(|i, _| qvel[self.prep.dof_adr[i]]),
        )
    }

    /// M(q) (armature included) and N(q, q̇) = qfrc_bias − qfrc_passive at the current state.
    pub fn truth(&self) -> (Matrix<N>, Vector<N>) {
        (self.m, self.n)
    }

    /// Each chain joint's damping, dry friction (frictionloss) and armature, as the chain has
    /// them (its `joint<j>.*` parameters).
    pub fn set_joints(&mut self, links: &[Link; N]) {
        let m = self.model.m_mut();
        let nv = m.nv as usize;
        let (d, f, a) = (
            arr_mut(m.dof_damping, nv),
            arr_mut(m.dof_frictionloss, nv),
            arr_mut(m.dof_armature, nv),
        );
        for (i, l) in links.iter().enumerate() {
            let k = self.prep.dof_adr[i];
            (d[k], f[k], a[k]) = (l.damping, l.friction, l.armature);
        }
        self.evaluate();
    }

    /// A payload on the last chain body: [mass, com x y z, ixx iyy izz ixy ixz iyz] in the
    /// chain's last joint frame (the chain's `payload.*`), merged with the body's own mass
    /// properties into MuJoCo's body_mass, body_ipos, body_iquat and body_inertia.
    pub fn set_payload(&mut self, p: &[f64; 10]) {
        let (mass, ipos, iquat, inertia) = self.own;
        let q = UnitQuaternion::from_quaternion(Quaternion::new(
            iquat[0], iquat[1], iquat[2], iquat[3],
        ));
        let r = q.to_rotation_matrix().into_inner();
        let own = Inertial {
            mass,
            com: Vector3::from(ipos),
            inertia: r * Matrix3::from_diagonal(&Vector3::from(inertia)) * r.transpose(),
        };
        let load = Inertial {
            mass: p[0],
            com: Vector3::new(p[1], p[2], p[3]) + self.prep.last_joint_pos,
            inertia: Matrix3::new(p[4], p[7], p[8], p[7], p[5], p[9], p[8], p[9], p[6]),
        };
        let all = if p[0] > 0.0 {
            own.merged(&load, &Matrix3::identity(), &Vector3::zeros())
        } else {
            own
        };
        let eig = all.inertia.symmetric_eigen();
        let mut rot = eig.eigenvectors;
        if rot.determinant() < 0.0 {
            rot.column_mut(0).neg_mut();
        }
        let qn = UnitQuaternion::from_matrix(&rot);
        let b = self.prep.last_body;
        let m = self.model.m_mut();
        let nb = m.nbody as usize;
        arr_mut(m.body_mass, nb)[b] = all.mass;
        arr_mut(m.body_ipos, 3 * nb)[3 * b..3 * b + 3].copy_from_slice(all.com.as_slice());
        arr_mut(m.body_iquat, 4 * nb)[4 * b..4 * b + 4].copy_from_slice(&[qn.w, qn.i, qn.j, qn.k]);
        let e = eig.eigenvalues;
        arr_mut(m.body_inertia, 3 * nb)[3 * b..3 * b + 3].copy_from_slice(&[
            e[0].max(0.0),
            e[1].max(0.0),
            e[2].max(0.0),
        ]);
        // mj_setConst recomputes the model's derived constants at the reference posture, in
        // this data: the state is put back after it.
        let (q, qd) = self.state();
        unsafe { ffi::mj_setConst(self.model.0.as_ptr(), self.data.ptr()) };
        let applied: Vector<N> = {
            let f = arr(self.data.d().qfrc_applied, N);
            Vector::<N>::from_fn(|i, _| f[self.prep.dof_adr[i]])
        };
        self.set_state(&q, &qd);
        let f = arr_mut(self.data.d().qfrc_applied, N);
        for i in 0..N {
            f[self.prep.dof_adr[i]] = applied[i];
        }
    }
}

/// MuJoCo's own heap use, for allocation tests: from [`count_allocations`] on, every
/// `mju_malloc` (MuJoCo's allocator, which Rust's global allocator does not see) is counted.
pub mod testing {
    use super::ffi;
    use std::sync::atomic::{AtomicU64, Ordering};

    static MJ_ALLOCS: AtomicU64 = AtomicU64::new(0);

    unsafe extern "C" fn counting_malloc(n: usize) -> *mut std::ffi::c_void {
        MJ_ALLOCS.fetch_add(1, Ordering::Relaxed);
        // MuJoCo's default: 64-byte aligned blocks.
        unsafe { libc::aligned_alloc(64, n.div_ceil(64).max(1) * 64) }
    }
    unsafe extern "C" fn plain_free(p: *mut std::ffi::c_void) {
        unsafe { libc::free(p) }
    }

    /// Routes MuJoCo's allocations through a counter (frees stay the C library's `free`).
    pub fn count_allocations() {
        unsafe {
            ffi::mju_user_malloc = Some(counting_malloc);
            ffi::mju_user_free = Some(plain_free);
        }
    }

    /// MuJoCo's allocations since [`count_allocations`].
    pub fn allocations() -> u64 {
        MJ_ALLOCS.load(Ordering::Relaxed)
    }
}
