//! A real Orthanc (Debian's `orthanc` and `orthanc-dicomweb`) for the
//! DICOMweb tests: a child process on a free loopback port with its own
//! storage and authentication on, stopped when dropped. Without Orthanc
//! `start` prints SKIPPED; under PENUMBRA_REQUIRE_TOOLS that is a failure.

use std::io::Write;
use std::net::TcpListener;
use std::path::{Path, PathBuf};
use std::process::{Child, Command};
use std::time::{Duration, Instant};

pub const USER: &str = "radiologist";
pub const PASSWORD: &str = "c0rrect-h0rse";

/// An Orthanc child process on 127.0.0.1, stopped when dropped.
pub struct Orthanc {
    child: Child,
    /// `http://127.0.0.1:PORT`
    pub base: String,
    dir: tempfile::TempDir,
}

impl Orthanc {
    pub fn start(test: &str) -> Option<Orthanc> {
        let binary = orthanc_binary(test)?;
        let plugin =
            ["/usr/share/orthanc/plugins/libOrthancDicomWeb.so", "/usr/lib/orthanc/plugins/libOrthancDicomWeb.so"]
                .into_iter()
                .map(PathBuf::from)
                .find(|p| p.is_file());
        let Some(plugin) = plugin else {
            skip(test, "Orthanc's DICOMweb plugin (orthanc-dicomweb)");
            return None;
        };
        let dir = tempfile::tempdir().unwrap();
        let port = free_port();
        // Orthanc 1.10 cannot bind one address: "RemoteAccessAllowed": false
        // makes it refuse every client but this machine, and its DICOM
        // listener stays off.
        let config = serde_json::json!({
            "Name": "penumbra-test",
            "StorageDirectory": dir.path().join("storage"),
            "IndexDirectory": dir.path().join("storage"),
            "HttpPort": port,
            "DicomServerEnabled": false,
            "RemoteAccessAllowed": false,
            "AuthenticationEnabled": true,
            "RegisteredUsers": { USER: PASSWORD },
            "HttpThreadsCount": 8,
            "Plugins": [plugin],
            "DicomWeb": { "Enable": true, "Root": "/dicom-web/" },
        });
        let config_path = dir.path().join("orthanc.json");
        std::fs::write(&config_path, config.to_string()).unwrap();
        let log = std::fs::File::create(dir.path().join("orthanc.log")).unwrap();
        let child = Command::new(binary)
            .arg(&config_path)
            .stdout(log.try_clone().unwrap())
            .stderr(log)
            .spawn()
            .expect("start Orthanc");
        let mut orthanc = Orthanc { child, base: format!("http://127.0.0.1:{port}"), dir };
        orthanc.wait_until_up();
        Some(orthanc)
    }

    fn wait_until_up(&mut self) {
        let start = Instant::now();
        loop {
            if let Some(status) = self.child.try_wait().unwrap() {
                panic!("Orthanc exited ({status}): {}", self.log());
            }
            let answer = agent().get(format!("{}/system", self.base)).header("Authorization", basic()).call();
            if answer.is_ok_and(|r| r.status() == 200) {
                return;
            }
            assert!(start.elapsed() < Duration::from_secs(30), "Orthanc did not start: {}", self.log());
            std::thread::sleep(Duration::from_millis(100));
        }
    }

    fn log(&self) -> String {
        std::fs::read_to_string(self.dir.path().join("orthanc.log")).unwrap_or_default()
    }

    pub fn dicomweb(&self) -> String {
        format!("{}/dicom-web", self.base)
    }

    /// Stores every file of `folder` (`POST /instances`).
    pub fn store(&self, folder: &Path) {
        for entry in std::fs::read_dir(folder).unwrap() {
            let bytes = std::fs::read(entry.unwrap().path()).unwrap();
            let r = agent()
                .post(format!("{}/instances", self.base))
                .header("Authorization", basic())
                .send(&bytes[..])
                .expect("store an instance in Orthanc");
            assert_eq!(r.status(), 200);
        }
    }
}

impl Drop for Orthanc {
    fn drop(&mut self) {
        let _ = self.child.kill();
        let _ = self.child.wait();
    }
}

fn orthanc_binary(test: &str) -> Option<PathBuf> {
    // Debian puts it in /usr/sbin, which is not on every user's PATH.
    let on_path = std::env::var_os("PATH")
        .into_iter()
        .flat_map(|p| std::env::split_paths(&p).collect::<Vec<_>>())
        .map(|d| d.join("Orthanc"))
        .chain([PathBuf::from("/usr/sbin/Orthanc")])
        .find(|p| p.is_file());
    if on_path.is_none() {
        skip(test, "Orthanc (Debian's orthanc package)");
    }
    on_path
}

fn skip(test: &str, what: &str) {
    assert!(
        std::env::var_os("PENUMBRA_REQUIRE_TOOLS").is_none(),
        "{test}: {what} is not installed, and PENUMBRA_REQUIRE_TOOLS is set (see .ci/run for the packages)"
    );
    let _ = writeln!(std::io::stderr(), "SKIPPED {test}: {what} not found (.ci/run lists the Debian packages)");
}

pub fn agent() -> ureq::Agent {
    ureq::Agent::config_builder().http_status_as_error(false).build().new_agent()
}

pub fn basic() -> String {
    // "radiologist:c0rrect-h0rse"
    "Basic cmFkaW9sb2dpc3Q6YzBycmVjdC1oMHJzZQ==".to_string()
}

pub fn free_port() -> u16 {
    TcpListener::bind("127.0.0.1:0").unwrap().local_addr().unwrap().port()
}
