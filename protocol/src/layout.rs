//! The wire layout, documented and checked: every message's fields with their C type, offset and
//! size (from `offset_of!`, so the table is the compiler's truth), its iceoryx2 type name, and the
//! C header `protocol/include/ramp.h` generated from it ([`c_header`]) for the official iceoryx2
//! C/C++ bindings and for ctypes. Tests fail when a field is missing from the table (a gap or a
//! size mismatch) and when the committed header is stale.

use crate::*;
use iceoryx2::prelude::ZeroCopySend;
use std::mem::{align_of, offset_of, size_of, size_of_val};

/// One field.
#[derive(Debug, Clone, PartialEq)]
pub struct Field {
    pub name: &'static str,
    /// C element type (`uint64_t`, `double`, …).
    pub c_type: &'static str,
    /// Array dimensions in C syntax (`[8]`, `[32][24]`), empty for a scalar.
    pub dims: String,
    pub offset: usize,
    pub size: usize,
}

/// One message type.
#[derive(Debug, Clone, PartialEq)]
pub struct TypeLayout {
    pub rust: &'static str,
    /// The iceoryx2 type name every process (and every other language) must use.
    pub type_name: &'static str,
    pub size: usize,
    pub align: usize,
    pub fields: Vec<Field>,
}

macro_rules! layout {
    ($t:ty, [$( $f:ident : $c:literal $dims:expr ),* $(,)?]) => {{
        let v = <$t>::default();
        TypeLayout {
            rust: stringify!($t),
            // SAFETY: type_name is a plain string the derive returns (the call is `unsafe` only
            // because a hand-written impl could lie about its layout).
            type_name: unsafe { <$t as ZeroCopySend>::type_name() },
            size: size_of::<$t>(),
            align: align_of::<$t>(),
            fields: vec![$( Field {
                name: stringify!($f),
                c_type: $c,
                dims: $dims,
                offset: offset_of!($t, $f),
                size: size_of_val(&v.$f),
            } ),*],
        }
    }};
}

fn d(n: usize) -> String {
    format!("[{n}]")
}

/// Every message of the protocol, in header order.
pub fn layouts() -> Vec<TypeLayout> {
    let s = String::new;
    let j = d(MAX_JOINTS);
    vec![
        layout!(Sample, [
            k: "uint64_t" s(), t_k_ns: "uint64_t" s(), publish_ns: "uint64_t" s(),
            n: "uint32_t" s(), flags: "uint32_t" s(),
            q: "double" j.clone(), qd: "double" j.clone(), tau: "double" j.clone(),
        ]),
        layout!(Command, [
            k: "uint64_t" s(), recv_ns: "uint64_t" s(), compute_ns: "uint64_t" s(),
            send_ns: "uint64_t" s(), n: "uint32_t" s(), flags: "uint32_t" s(),
            tau: "double" j.clone(),
        ]),
        layout!(Telemetry, [
            k: "uint64_t" s(), t_k_ns: "uint64_t" s(), recv_ns: "uint64_t" s(),
            interarrival_ns: "uint64_t" s(), estimate_ns: "uint64_t" s(), cycle_ns: "uint64_t" s(),
            n: "uint32_t" s(), flags: "uint32_t" s(), lost: "uint32_t" s(), after_gap: "uint32_t" s(),
            q_ref: "double" j.clone(), qd_ref: "double" j.clone(), qdd_ref: "double" j.clone(),
            e: "double" j.clone(), tau: "double" j.clone(), m_bar: "double" d(MAT),
            n_bar: "double" j.clone(), cond: "double" s(), residual: "double" s(),
            m_rank: "uint32_t" s(), reserved: "uint32_t" s(),
        ]),
        layout!(Truth, [
            k: "uint64_t" s(), t_k_ns: "uint64_t" s(), wake_ns: "uint64_t" s(),
            publish_ns: "uint64_t" s(), cmd_arrival_ns: "uint64_t" s(), applied_ns: "uint64_t" s(),
            epoch: "uint64_t" s(), misses: "uint64_t" s(), n: "uint32_t" s(), flags: "uint32_t" s(),
            q: "double" j.clone(), qd: "double" j.clone(), tau: "double" j.clone(),
            m: "double" d(MAT), n_vec: "double" j.clone(),
        ]),
        layout!(ParamRequest, [
            op: "uint32_t" s(), count: "uint32_t" s(), id: "uint64_t" s(),
            names: "uint8_t" format!("[{MAX_PARAMS}][{PARAM_NAME_LEN}]"),
            values: "double" d(MAX_PARAMS),
        ]),
        layout!(ParamResponse, [
            accepted: "uint32_t" s(), count: "uint32_t" s(), id: "uint64_t" s(),
            known: "uint32_t" s(), _pad: "uint32_t" s(), effective_k: "uint64_t" s(),
            epoch: "uint64_t" s(), names: "uint8_t" format!("[{MAX_PARAMS}][{PARAM_NAME_LEN}]"),
            values: "double" d(MAX_PARAMS), reason: "uint8_t" d(REASON_LEN),
        ]),
        layout!(SettingsRequest, [
            op: "uint32_t" s(), _pad: "uint32_t" s(), id: "uint64_t" s(),
            text: "uint8_t" d(SETTINGS_LEN),
        ]),
        layout!(SettingsResponse, [
            accepted: "uint32_t" s(), known: "uint32_t" s(), id: "uint64_t" s(),
            effective_k: "uint64_t" s(), reason: "uint8_t" d(REASON_LEN),
            text: "uint8_t" d(SETTINGS_LEN),
        ]),
        layout!(SettingsChange, [
            k: "uint64_t" s(), text: "uint8_t" d(SETTINGS_LEN),
        ]),
    ]
}

/// `protocol/include/ramp.h`: the structs, constants and flags, with static asserts of every
/// offset and size, so a C or C++ program that includes it cannot silently disagree.
pub fn c_header() -> String {
    let mut o = String::new();
    o.push_str("/* ramp wire protocol: generated by `protocol::layout::c_header` (do not edit;\n * `cargo test -p protocol` fails when this file is stale). All times are CLOCK_MONOTONIC ns;\n * every latency is measured from t_k_ns. Matrices are row-major with stride RAMP_MAX_JOINTS. */\n");
    o.push_str("#ifndef RAMP_H\n#define RAMP_H\n\n#include <stddef.h>\n#include <stdint.h>\n\n");
    o.push_str(&format!("#define RAMP_MAX_JOINTS {MAX_JOINTS}\n#define RAMP_PARAM_NAME_LEN {PARAM_NAME_LEN}\n#define RAMP_MAX_PARAMS {MAX_PARAMS}\n#define RAMP_REASON_LEN {REASON_LEN}\n#define RAMP_SETTINGS_LEN {SETTINGS_LEN}\n#define RAMP_PERIOD_NS {PERIOD_NS}ull\n\n"));
    for (name, v) in flag_list() {
        o.push_str(&format!("#define RAMP_FLAG_{name} 0x{v:08x}u\n"));
    }
    o.push_str("\n/* ParamRequest.op */\n#define RAMP_PARAM_GET 0u\n#define RAMP_PARAM_SET 1u\n#define RAMP_PARAM_OUTCOME 2u\n\n");
    for t in layouts() {
        o.push_str(&format!("/* iceoryx2 type name: \"{}\" */\n#define RAMP_TYPE_NAME_{} \"{}\"\ntypedef struct ramp_{} {{\n", t.type_name, t.rust.to_uppercase(), t.type_name, t.rust));
        for f in &t.fields {
            o.push_str(&format!("    {} {}{};\n", f.c_type, f.name, f.dims));
        }
        o.push_str(&format!("}} ramp_{};\n", t.rust));
        o.push_str(&format!("_Static_assert(sizeof(ramp_{0}) == {1}, \"ramp_{0} size\");\n_Static_assert(_Alignof(ramp_{0}) == {2}, \"ramp_{0} alignment\");\n", t.rust, t.size, t.align));
        for f in &t.fields {
            o.push_str(&format!(
                "_Static_assert(offsetof(ramp_{0}, {1}) == {2}, \"ramp_{0}.{1}\");\n",
                t.rust, f.name, f.offset
            ));
        }
        o.push('\n');
    }
    o.push_str("#endif /* RAMP_H */\n");
    o
}

/// The flag bits by name.
pub fn flag_list() -> Vec<(&'static str, u32)> {
    use crate::flags::*;
    vec![
        ("MISSED", MISSED),
        ("SAFE_TORQUE", SAFE_TORQUE),
        ("PARAM_CHANGE", PARAM_CHANGE),
        ("BAD_COMMAND", BAD_COMMAND),
        ("END_OF_RUN", END_OF_RUN),
        ("SATURATED", SATURATED),
        ("OUT_OF_RANGE", OUT_OF_RANGE),
        ("NON_FINITE_SAMPLE", NON_FINITE_SAMPLE),
        ("SEQ_GAP", SEQ_GAP),
        ("ILL_CONDITIONED", ILL_CONDITIONED),
        ("NON_FINITE_SOLVE", NON_FINITE_SOLVE),
        ("STEP_CLIPPED", STEP_CLIPPED),
        ("EIG_FLOOR", EIG_FLOOR),
        ("WARMING_UP", WARMING_UP),
        ("TORQUE_LIMIT", TORQUE_LIMIT),
        ("NON_FINITE_TORQUE", NON_FINITE_TORQUE),
        ("M_HELD", M_HELD),
        ("SETTINGS_CHANGE", SETTINGS_CHANGE),
        ("COMMISSIONING", COMMISSIONING),
        ("SCALE_UNMEASURED", SCALE_UNMEASURED),
        ("NO_TELEMETRY", NO_TELEMETRY),
    ]
}

/// The layout as a markdown table (for the docs).
pub fn markdown() -> String {
    let mut o = String::new();
    for t in layouts() {
        o.push_str(&format!("### `{}` — type name `{}`, {} bytes, align {}\n\n| field | C type | offset | size |\n|---|---|---|---|\n", t.rust, t.type_name, t.size, t.align));
        for f in &t.fields {
            o.push_str(&format!(
                "| `{}` | `{}{}` | {} | {} |\n",
                f.name, f.c_type, f.dims, f.offset, f.size
            ));
        }
        o.push('\n');
    }
    o
}

#[cfg(test)]
mod tests {
    use super::*;
    use std::path::Path;

    #[test]
    fn every_field_is_in_the_table_without_gaps_or_overlaps() {
        for t in layouts() {
            let mut end = 0;
            for f in &t.fields {
                assert_eq!(
                    f.offset, end,
                    "{}.{}: a field is missing before it (or padding)",
                    t.rust, f.name
                );
                end = f.offset + f.size;
            }
            assert_eq!(
                end,
                t.size,
                "{}: fields after {} are missing",
                t.rust,
                t.fields.last().unwrap().name
            );
            assert_eq!(t.align, 8, "{}", t.rust);
            // Versioned: "ramp::Name/vN" (Telemetry is v3: v2's `after_gap` took its padding, v3 added `m_rank`).
            let version = t.type_name.rsplit_once("/v").map(|(_, v)| v.parse::<u32>());
            assert!(
                t.type_name.starts_with("ramp::") && matches!(version, Some(Ok(v)) if v >= 1),
                "{}",
                t.type_name
            );
        }
    }

    #[test]
    fn a_few_offsets_by_hand() {
        // Sample: k, t_k_ns, publish_ns (3 × 8), n, flags (2 × 4) = 32, then q at 32, qd at 96.
        assert_eq!(offset_of!(Sample, q), 32);
        assert_eq!(offset_of!(Sample, qd), 32 + 8 * MAX_JOINTS);
        assert_eq!(size_of::<Sample>(), 32 + 3 * 8 * MAX_JOINTS);
        // ParamRequest: op + count (8), id (8), names 32 × 24 = 768, values 32 × 8.
        assert_eq!(offset_of!(ParamRequest, names), 16);
        assert_eq!(size_of::<ParamRequest>(), 16 + 768 + 256);
    }

    /// A committed generated file equals what the code generates now (or is rewritten, with
    /// `RAMP_WRITE_HEADER=1`).
    fn check_generated(rel: &str, fresh: &str) {
        let path = Path::new(env!("CARGO_MANIFEST_DIR")).join(rel);
        if std::env::var_os("RAMP_WRITE_HEADER").is_some() {
            std::fs::create_dir_all(path.parent().unwrap()).unwrap();
            std::fs::write(&path, fresh).unwrap();
        }
        let committed = std::fs::read_to_string(&path).unwrap_or_default();
        assert!(
            committed == fresh,
            "{} is stale: regenerate with `RAMP_WRITE_HEADER=1 cargo test -p protocol`",
            path.display()
        );
    }

    #[test]
    fn the_committed_c_header_is_the_generated_one() {
        check_generated("include/ramp.h", &c_header());
    }

    #[test]
    fn the_committed_layout_doc_is_the_generated_one() {
        let fresh = format!(
            "# The wire protocol\n\nGenerated by `protocol::layout::markdown` (`cargo test -p protocol` fails when this file is stale; regenerate with `RAMP_WRITE_HEADER=1 cargo test -p protocol`). The C header with the same layout and static asserts is [`protocol/include/ramp.h`](../protocol/include/ramp.h). Every message is `#[repr(C)]`, little-endian on x86-64, 8-byte aligned; `n` is the number of joints in use, arrays are sized for `MAX_JOINTS` = {MAX_JOINTS}; matrices are row-major with stride `MAX_JOINTS`; strings are zero-padded UTF-8.\n\n{}",
            markdown()
        );
        check_generated("../docs/wire.md", &fresh);
    }

    #[test]
    fn the_header_compiles_and_its_asserts_hold_in_c() {
        let dir = std::env::temp_dir().join(format!("ramp-h-{}", std::process::id()));
        std::fs::create_dir_all(&dir).unwrap();
        let h = dir.join("ramp.h");
        std::fs::write(&h, c_header()).unwrap();
        let c = dir.join("t.c");
        std::fs::write(&c, "#include \"ramp.h\"\nint main(void) { ramp_Sample s; s.n = 2; return (int)s.n - 2; }\n").unwrap();
        let o = std::process::Command::new("cc")
            .args(["-std=c11", "-Wall", "-Werror", "-fsyntax-only"])
            .arg(&c)
            .output()
            .expect("a C compiler (cc) is needed to check the header");
        assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    }
}
