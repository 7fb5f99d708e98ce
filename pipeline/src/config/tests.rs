//! The configuration parsed from text: every section, its defaults and its errors.

use std::net::SocketAddr;

use super::*;

fn parse(text: &str) -> Result<Config, ConfigError> {
    Config::parse(text, "rig.toml", Path::new("/rigs"))
}

const FULL: &str = r#"
[eop]
file = "eop/finals2000A.all"

[mount]
roll_deg = 180.0
pitch_deg = 0.0
yaw_deg = 0.0

[window]
frames = 300

[refraction]
model = "bennett"
pressure_kpa = 101.0
temperature_c = 10.0

[errors]
tracker_cross_arcsec = 15.0
tracker_roll_arcsec = 100.0
accel_ug = 100.0
alignment_deg = 0.01
gravity_ug = 50.0
clock_s = 0.5

[site]
deflection_xi_arcsec = 0.0
deflection_eta_arcsec = 0.0

[[source]]
name = "tracker"
role = "tracker"
protocol = "sagitta"
device = "/dev/ttyUSB0"
baud = 115200

[[source]]
name = "tilt"
role = "inclinometer"
protocol = "cia410"
can = "can0"
node_id = 0x10
resolution_deg = 0.0001

[[source]]
name = "gps"
role = "time"
protocol = "nmea"
replay = "rec/nmea.bin"
pace = "fast"

[publish]
tcp = "127.0.0.1:2949"

[budget]
latitude_deg = 35.0
longitude_deg = 50.0
"#;

#[test]
fn contract_example_parses() {
    let c = parse(FULL).expect("valid");
    assert_eq!(
        c.eop.as_ref().map(|e| e.file.clone()),
        Some(PathBuf::from("/rigs/eop/finals2000A.all"))
    );
    assert_eq!(c.mount.map(|m| m.roll_deg), Some(180.0));
    assert_eq!(c.window.length, WindowLength::Frames(300));
    assert_eq!(c.window.min_frames, 150);
    assert_eq!(c.sources.len(), 3);
    assert_eq!(c.sources[1].protocol_keys.len(), 2);
    assert_eq!(
        c.sources[2].input,
        Input::Replay {
            paths: vec![PathBuf::from("/rigs/rec/nmea.bin")],
            format: ReplayFormat::Auto,
            pace: Pace::Fast
        }
    );
    assert!(c.site.is_some());
    assert_eq!(
        c.publish.as_ref().and_then(|p| p.tcp),
        "127.0.0.1:2949".parse::<SocketAddr>().ok()
    );
    assert!(c.for_budget().is_ok());
    // A live serial tracker is not something `solve` can read.
    let e = c.for_solve().expect_err("live source");
    assert_eq!(e.key, "source[0].replay");
    assert!(c.for_service().is_ok());
}

fn err(text: &str) -> ConfigError {
    parse(text).expect_err("should be rejected")
}

#[test]
fn fsync_policies() {
    let publish = |extra: &str| {
        parse(&format!("[publish]\nfile = \"fix.log\"\n{extra}"))
            .map(|c| c.publish.map(|p| p.fsync))
    };
    assert_eq!(publish("").ok(), Some(Some(Fsync::Always)));
    assert_eq!(
        publish("fsync = \"never\"\n").ok(),
        Some(Some(Fsync::Never))
    );
    assert_eq!(
        publish("fsync = \"interval\"\nfsync_interval_s = 2.5\n").ok(),
        Some(Some(Fsync::Interval(2.5)))
    );
    let key = |extra: &str| publish(extra).expect_err("rejected").key;
    assert_eq!(key("fsync = \"interval\"\n"), "publish.fsync_interval_s");
    assert_eq!(
        key("fsync = \"interval\"\nfsync_interval_s = 0.0\n"),
        "publish.fsync_interval_s"
    );
    assert_eq!(key("fsync_interval_s = 1.0\n"), "publish.fsync_interval_s");
    assert_eq!(key("fsync = \"sometimes\"\n"), "publish.fsync");
}

#[test]
fn unknown_keys_are_named() {
    let e = err("[window]\nframs = 300\n");
    assert_eq!(e.key, "window.frams");
    assert!(e.reason.contains("unknown"), "{e}");
    assert_eq!(err("[windows]\nframes = 3\n").key, "windows");
    assert_eq!(err("[errors]\nclock = 1.0\n").key, "errors.clock");
}

#[test]
fn bad_values_are_named() {
    let e = err("[window]\nframes = \"many\"\n");
    assert_eq!(e.key, "window.frames");
    assert_eq!(err("[window]\nframes = 0\n").key, "window.frames");
    assert_eq!(
        err("[window]\nframes = 10\nseconds = 5.0\n").key,
        "window.seconds"
    );
    assert_eq!(
        err("[window]\nframes = 10\nmin_frames = 11\n").key,
        "window.min_frames"
    );
    assert_eq!(
        err("[refraction]\nmodel = \"saastamoinen\"\n").key,
        "refraction.model"
    );
    assert_eq!(
        err("[refraction]\nmodel = \"erfa\"\nhumidity_pct = 120.0\n").key,
        "refraction.humidity_pct"
    );
    assert_eq!(
        err("[refraction]\nmodel = \"erfa\"\nwavelength_um = 0.1\n").key,
        "refraction.wavelength_um"
    );
    assert_eq!(err("[errors]\naccel_ug = -1.0\n").key, "errors.accel_ug");
    assert_eq!(err("[publish]\ntcp = \"localhost\"\n").key, "publish.tcp");
    assert_eq!(
        err("[budget]\nlatitude_deg = 95.0\nlongitude_deg = 0.0\n").key,
        "budget.latitude_deg"
    );
    assert_eq!(
        err("[budget]\nlongitude_deg = 0.0\n").key,
        "budget.latitude_deg"
    );
    assert_eq!(err("[eop]\n").key, "eop.file");
    assert_eq!(err("window = 3\n").key, "window");
    assert_eq!(err("[window\n").key, "(syntax)");
}

#[test]
fn source_errors_are_named() {
    let base = "[[source]]\nname = \"t\"\nrole = \"tracker\"\n";
    let e = err(&format!("{base}protocol = \"sagita\"\nreplay = \"x\"\n"));
    assert_eq!(e.key, "source[0].protocol");
    let e = err(&format!("{base}protocol = \"sagitta\"\n"));
    assert_eq!(e.key, "source[0].replay");
    let e = err(&format!(
        "{base}protocol = \"sagitta\"\nreplay = \"x\"\nbaud = 9600\n"
    ));
    assert_eq!(e.key, "source[0].baud");
    let e = err(&format!("{base}protocol = \"sagitta\"\ncan = \"can0\"\n"));
    assert_eq!(e.key, "source[0].can");
    let e = err(&format!("{base}protocol = \"cia410\"\nreplay = \"x\"\n"));
    assert_eq!(e.key, "source[0].role");
    let e = err(&format!(
        "{base}protocol = \"sagitta\"\nreplay = \"x\"\npps = \"/dev/pps0\"\n"
    ));
    assert_eq!(e.key, "source[0].pps");
    let e = err(&format!(
            "{base}protocol = \"sagitta\"\nreplay = \"x\"\n[[source]]\nname = \"t\"\nrole = \"tracker\"\nprotocol = \"sagitta\"\nreplay = \"y\"\n"
        ));
    assert_eq!(e.key, "source[1].name");
}

#[test]
fn command_requirements() {
    let c = parse("[budget]\nlatitude_deg = 1.0\nlongitude_deg = 2.0\n[mount]\n").expect("ok");
    assert_eq!(c.for_budget().expect_err("no errors").key, "errors");
    assert_eq!(c.for_solve().expect_err("no eop").key, "eop");
    let c = parse("[eop]\nfile = \"f\"\n[mount]\n").expect("ok");
    assert_eq!(c.for_solve().expect_err("no sources").key, "source");
}

#[test]
fn defaults_and_time_options() {
    let c = parse(
            "[[source]]\nname = \"g\"\nrole = \"time\"\nprotocol = \"nmea\"\nreplay = \"g.bin\"\npps = \"/dev/pps0\"\n",
        )
        .expect("ok");
    let s = &c.sources[0];
    assert_eq!(s.time.pps, Some(PathBuf::from("/dev/pps0")));
    assert_eq!(s.time.pps_pairing, PpsPairing::Before);
    assert!(s.time.sigma_s < 1e-3);
    assert_eq!(c.errors, Errors::default());
    assert_eq!(c.window, Window::default());
    let c = parse("[window]\nseconds = 60.0\n").expect("ok");
    assert_eq!(c.window.length, WindowLength::Seconds(60.0));
    assert_eq!(c.window.min_frames, 10);
}

#[test]
fn mqtt_section_parses_and_names_its_errors() {
    let mqtt = |body: &str| {
        parse(&format!(
            "[publish]\ntcp = \"127.0.0.1:2949\"\n[publish.mqtt]\n{body}"
        ))
        .map(|c| c.publish.and_then(|p| p.mqtt))
    };
    // the interface's example, relative paths resolved against the file's directory.
    let m = mqtt(
        "url = \"mqtt://127.0.0.1:1883\"\nclient_id = \"starfix-rig01\"\n\
         topic_prefix = \"starfix/rig01\"\nqos = 1\nusername = \"rig01\"\n\
         password_file = \"mqtt-password\"\nspool_dir = \"spool\"\n",
    )
    .expect("valid")
    .expect("present");
    assert_eq!(
        (m.host.as_str(), m.port, m.tls, m.qos),
        ("127.0.0.1", 1883, false, 1)
    );
    assert_eq!(m.password_file, Some(PathBuf::from("/rigs/mqtt-password")));
    assert_eq!(m.spool_dir, PathBuf::from("/rigs/spool"));
    // 64 MiB default bound.
    assert_eq!(m.spool_max_bytes, 64 * 1024 * 1024);
    let base = "client_id = \"c\"\ntopic_prefix = \"t\"\nspool_dir = \"s\"\n";
    // mqtts defaults to 8883.
    let m = mqtt(&format!(
        "url = \"mqtts://broker.example\"\nca_file = \"ca.pem\"\n{base}"
    ))
    .expect("valid")
    .expect("present");
    assert_eq!((m.port, m.tls), (8883, true));
    // Each bad body (before `base`, which completes the required keys) and the key named.
    let cases = [
        ("url = \"http://x\"\n", "url"),
        ("url = \"mqtt://x:0\"\n", "url"),
        ("url = \"mqtt://x\"\nqos = 2\n", "qos"),
        ("url = \"mqtts://x\"\n", "ca_file"),
        ("url = \"mqtt://x\"\nusername = \"u\"\n", "password_file"),
        ("url = \"mqtt://x\"\ntopic_prefix2 = 1\n", "topic_prefix2"),
        ("url = \"mqtt://x\"\nspool_max_mb = -1.0\n", "spool_max_mb"),
    ];
    for (body, k) in cases {
        let e = mqtt(&format!("{body}{base}")).expect_err(body);
        assert_eq!(e.key, format!("publish.mqtt.{k}"), "{body}");
    }
    let key = |body: &str| mqtt(body).expect_err("rejected").key;
    assert_eq!(
        key("url = \"mqtt://x\"\nclient_id = \"c\"\ntopic_prefix = \"t\"\n"),
        "publish.mqtt.spool_dir"
    );
    assert_eq!(
        key("url = \"mqtt://x\"\nclient_id = \"c\"\ntopic_prefix = \"a/#\"\nspool_dir = \"s\"\n"),
        "publish.mqtt.topic_prefix"
    );
}

#[test]
fn replay_takes_a_list_or_a_glob_sorted_by_name() {
    let dir = std::env::temp_dir().join(format!("starfix-replay-glob-{}", std::process::id()));
    std::fs::create_dir_all(dir.join("logs")).expect("mkdir");
    // Written out of order: the glob's order is the names'.
    for name in ["t-03.log", "t-01.log.gz", "t-02.log", "other.txt"] {
        std::fs::write(dir.join("logs").join(name), b"").expect("write");
    }
    let source = |replay: &str| {
        format!("[[source]]\nname = \"t\"\nrole = \"tracker\"\nprotocol = \"sagitta\"\nreplay = {replay}\n")
    };
    let paths = |text: &str| match Config::parse(text, "rig.toml", &dir) {
        Ok(c) => match &c.sources[0].input {
            Input::Replay { paths, .. } => Ok(paths.clone()),
            other => panic!("{other:?}"),
        },
        Err(e) => Err(e),
    };
    let logs = |names: &[&str]| -> Vec<PathBuf> {
        names.iter().map(|n| dir.join("logs").join(n)).collect()
    };
    assert_eq!(
        paths(&source("\"logs/t-*.log*\"")).expect("glob"),
        logs(&["t-01.log.gz", "t-02.log", "t-03.log"])
    );
    // A list keeps its order; its entries may be globs; a missing named file is left for
    // whoever opens it.
    assert_eq!(
        paths(&source(
            "[\"logs/t-03.log\", \"logs/t-0[12]*\", \"later.log\"]"
        ))
        .expect("list"),
        [
            logs(&["t-03.log", "t-01.log.gz", "t-02.log"]),
            vec![dir.join("later.log")]
        ]
        .concat()
    );
    let e = paths(&source("\"logs/none-*.log\"")).expect_err("no match");
    assert_eq!(e.key, "source[0].replay");
    assert!(
        e.reason.contains("none-*.log") && e.reason.contains("matches no file"),
        "{e}"
    );
    let e = paths(&source("[]")).expect_err("empty");
    assert_eq!(e.key, "source[0].replay");
    let e = paths(&source("[\"a.log\", 3]")).expect_err("not a string");
    assert_eq!(e.key, "source[0].replay");
    let _ = std::fs::remove_dir_all(&dir);
}

#[test]
fn site_keys_models_and_references() {
    let site = |body: &str| parse(&format!("[site]\n{body}\n")).map(|c| c.site.expect("site"));
    // Legacy: an empty [site] is the configured deflection 0, 0.
    let s = site("").expect("empty");
    assert_eq!(s.deflections.as_ref().map(|d| d.name()), Some("config"));
    assert!(s.reference.is_none() && s.gga_reference);
    assert!(!site("gga_reference = false").expect("off").gga_reference);
    // A reference alone: no deflection for geodetic output, the default σ.
    let s = site("geodetic_lat_deg = 48.2\ngeodetic_lon_deg = 16.4").expect("reference");
    assert!(s.deflections.is_none());
    let r = s.reference.expect("reference");
    assert_eq!(
        (r.kind, r.lat_deg, r.sigma_m),
        ("site", 48.2, GEODETIC_SIGMA_M_DEFAULT)
    );
    assert!(site("gga_reference = true")
        .expect("gga")
        .deflections
        .is_none());
    // The bundled model, its σ by degree, an override.
    let s = site("gravity_model = \"egm96\"\nheight_m = 500.0").expect("egm96");
    assert_eq!(
        s.deflections.as_ref().and_then(|d| d.max_degree()),
        Some(360)
    );
    assert_eq!(s.model_sigma_arcsec(50.0), 4.0);
    let s = site("gravity_model = \"egm96\"\nmodel_sigma_arcsec = 2.5").expect("egm96");
    assert_eq!(s.model_sigma_arcsec(50.0), 2.5);
    // A configured deflection is known as well as σg says.
    let s = site("deflection_xi_arcsec = 1.0").expect("config");
    assert!((s.model_sigma_arcsec(50.0) - 10.313_240_312_354_818).abs() < 1e-9);
    for (body, key) in [
        (
            "gravity_model = \"egm96\"\ndeflection_xi_arcsec = 1.0",
            "site.gravity_model",
        ),
        ("height_m = 10.0", "site.height_m"),
        ("geodetic_lat_deg = 48.2", "site.geodetic_lon_deg"),
        ("geodetic_sigma_m = 1.0", "site.geodetic_sigma_m"),
        (
            "geodetic_lat_deg = 91.0\ngeodetic_lon_deg = 0.0",
            "site.geodetic_lat_deg",
        ),
        (
            "gravity_model = \"egm96\"\nmodel_sigma_arcsec = -1.0",
            "site.model_sigma_arcsec",
        ),
        ("gravity_model = \"no such model\"", "site.gravity_model"),
        (
            "gravity_model = \"missing/model.egm\"",
            "site.gravity_model",
        ),
        ("gga_reference = 1", "site.gga_reference"),
    ] {
        let e = site(body).expect_err(body);
        assert_eq!(e.key, key, "{body}: {e}");
    }
    // A name not found names every directory searched; a path names the file.
    let e = site("gravity_model = \"egm2008-nowhere\"").expect_err("missing");
    for d in crate::gravity::SYSTEM_DIRS {
        assert!(e.reason.contains(d), "{e}");
    }
    let e = site("gravity_model = \"missing/model.egm\"").expect_err("missing");
    assert!(e.reason.contains("/rigs/missing/model.egm"), "{e}");
}
