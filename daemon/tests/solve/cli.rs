//! End to end: the real `starfix` binary solves a rig's recordings (NDJSON on stdout,
//! exit 0), writes CSV and GeoJSON on request, and exits 78 naming the file and key on a
//! configuration error (docs/interface.md).

use std::process::Command;

use crate::support::*;
use fusion::sky::Refraction;

fn starfix() -> Command {
    Command::new(env!("CARGO_BIN_EXE_starfix"))
}

#[test]
fn binary_solves_recordings_and_reports_config_errors() {
    let mut rig = Rig::zenith();
    rig.frames = 450; // one full window of 300 and a partial one of 150 (the minimum)
    rig.faults.misidentified = vec![(20, 1.5)];
    let red = reducer(Refraction::Bennett {
        pressure_kpa: 101.0,
        temperature_c: 10.0,
    });
    let rec = record(&rig, &red);
    let dir = scratch("cli");
    let cfg = write(&dir, &rig, &rec, "[window]\nframes = 300\n");

    let objs = solve_binary(&cfg, &[]);
    let fixes: Vec<_> = objs.iter().filter(|o| o["class"] == "FIX").collect();
    assert_eq!(fixes.len(), 2, "{objs:#?}");
    assert_eq!(fixes[0]["seq"], 1);
    assert_eq!(fixes[1]["seq"], 2);
    assert_eq!(fixes[0]["rejected"], 1);
    assert_eq!(fixes[1]["frames"], 150);
    assert_eq!(fixes[1]["flags"][0], "partial");
    for f in &fixes {
        let e = errors_arcsec(f, &rig);
        assert!(e.iter().all(|v| v.abs() <= 0.05), "{e:?}");
        let az = f["azimuth"].as_f64().expect("azimuth");
        assert!((0.0..360.0).contains(&az));
        assert!(f["time"].as_str().expect("time").ends_with('Z'));
        assert!(f.get("lat_geodetic").is_none());
    }

    let csv = starfix()
        .args(["solve", "--format", "csv", "--config"])
        .arg(&cfg)
        .output()
        .expect("run starfix");
    assert_eq!(csv.status.code(), Some(0));
    let csv = String::from_utf8(csv.stdout).expect("utf8");
    assert_eq!(csv.lines().count(), 3, "{csv}");
    assert!(csv.starts_with("seq,time,lat,lon"));

    let gj = starfix()
        .args(["solve", "--format", "geojson", "--config"])
        .arg(&cfg)
        .output()
        .expect("run starfix");
    let doc: serde_json::Value = serde_json::from_slice(&gj.stdout).expect("geojson");
    assert_eq!(doc["features"].as_array().map(Vec::len), Some(2));

    // A typo in a key: exit 78, the message names the file and the key.
    let bad = dir.join("bad.toml");
    let text = std::fs::read_to_string(&cfg).expect("read") + "\n[window2]\nframes = 3\n";
    std::fs::write(&bad, text).expect("write");
    let out = starfix()
        .args(["solve", "--config"])
        .arg(&bad)
        .output()
        .expect("run starfix");
    assert_eq!(out.status.code(), Some(78));
    let err = String::from_utf8_lossy(&out.stderr);
    assert!(err.contains("bad.toml") && err.contains("window2"), "{err}");

    // A protocol key its decoder does not know: also 78, named under its source.
    let bad = dir.join("bad2.toml");
    let text = std::fs::read_to_string(&cfg)
        .expect("read")
        .replace("source_address = 0xE2", "source_adress = 0xE2");
    std::fs::write(&bad, text).expect("write");
    let out = starfix()
        .args(["solve", "--config"])
        .arg(&bad)
        .output()
        .expect("run starfix");
    assert_eq!(out.status.code(), Some(78));
    let err = String::from_utf8_lossy(&out.stderr);
    assert!(err.contains("source[1].source_adress"), "{err}");
}

/// The EOP file is parsed on a thread of its own while reading starts: its errors
/// are still exit 78 naming `eop.file` and the line, before any FIX, on both paths; a bad
/// EOP file is reported before a missing recording, as when the two were read in turn.
/// The threaded path reads the rows from a year before the first event on
/// (`pipeline::eop::load_from`): a damaged line before them is not read there (the fixes are
/// the intact file's), and `--serial` still reports it.
#[test]
fn eop_errors_are_reported_whichever_thread_reads_the_file() {
    let rig = Rig::zenith();
    let red = reducer(Refraction::None);
    let rec = record(&rig, &red);
    let dir = scratch("cli-eop");
    let cfg = write(&dir, &rig, &rec, "[window]\nframes = 300\n");
    let text = std::fs::read_to_string(&cfg).expect("read");

    // finals2000A.all with the MJD of the line of `day` garbled: the file's first line is
    // MJD 41684, one line a day, so `day` is line `day - 41684 + 1`.
    let finals = std::fs::read_to_string(eop_file()).expect("finals");
    let garbled = |day: i64| {
        let mut lines: Vec<String> = finals.lines().map(str::to_owned).collect();
        let i = usize::try_from(day - 41_684).expect("after the first line");
        assert_eq!(lines[i][7..15].trim(), format!("{day}.00"));
        lines[i].replace_range(7..15, "  4x1686");
        let path = dir.join(format!("broken-{day}.all"));
        std::fs::write(&path, lines.join("\n") + "\n").expect("write");
        (path, i + 1)
    };
    let eop_line = text
        .lines()
        .find(|l| l.starts_with("file = "))
        .expect("[eop] file")
        .to_owned();
    let with_eop = |path: &std::path::Path| {
        text.replace(
            &eop_line,
            &format!("file = {:?}", path.display().to_string()),
        )
    };
    // The recording's own day: every run reads it.
    let day = 40_587 + rig.start_us.div_euclid(86_400_000_000);
    let (broken, line) = garbled(day);
    let bad_eop = with_eop(&broken);
    let missing_rec = text.replace("rec/tilt.log", "rec/no-such-tilt.log");
    let both = bad_eop.replace("rec/tilt.log", "rec/no-such-tilt.log");

    for args in [&[][..], &["--serial"][..]] {
        let run = |name: &str, toml: &str| {
            let path = dir.join(name);
            std::fs::write(&path, toml).expect("write");
            let out = starfix()
                .arg("solve")
                .args(args)
                .arg("--config")
                .arg(&path)
                .output()
                .expect("run starfix");
            let err = String::from_utf8_lossy(&out.stderr).into_owned();
            (out.status.code(), out.stdout.is_empty(), err)
        };
        let (code, silent, err) = run("bad-eop.toml", &bad_eop);
        assert_eq!(code, Some(78), "{args:?}: {err}");
        assert!(silent, "{args:?}: no FIX before the EOP error");
        assert!(
            err.contains("eop.file")
                && err.contains(&broken.display().to_string())
                && err.contains(&format!("line {line}:")),
            "{args:?}: {err}"
        );
        let (code, silent, err) = run("missing-rec.toml", &missing_rec);
        assert_eq!(code, Some(78), "{args:?}: {err}");
        assert!(silent);
        assert!(
            err.contains("source[1].replay") && err.contains("no-such-tilt.log"),
            "{args:?}: {err}"
        );
        let (code, _, err) = run("both.toml", &both);
        assert_eq!(code, Some(78), "{args:?}: {err}");
        assert!(
            err.contains("eop.file") && !err.contains("source[1]"),
            "{args:?}: the EOP error first: {err}"
        );
    }

    // A line of 1973 damaged: not among the rows a threaded run reads, so it solves as with
    // the intact file; `--serial` reads the whole file and reports it.
    let (old, line) = garbled(41_686);
    let old_cfg = dir.join("old-line.toml");
    std::fs::write(&old_cfg, with_eop(&old)).expect("write");
    assert_eq!(solve_binary(&old_cfg, &[]), solve_binary(&cfg, &[]));
    let out = starfix()
        .args(["solve", "--serial", "--config"])
        .arg(&old_cfg)
        .output()
        .expect("run starfix");
    let err = String::from_utf8_lossy(&out.stderr);
    assert_eq!(out.status.code(), Some(78), "{err}");
    assert!(
        err.contains("eop.file") && err.contains(&format!("line {line}:")),
        "{err}"
    );
}
