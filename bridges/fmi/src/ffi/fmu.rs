//! Opening an FMU: unzip, description, platform binary, and instantiating
//! it ([`super::instance`] drives the instance through its life).

use std::ffi::CString;
use std::io::Read;
use std::path::{Path, PathBuf};
use std::sync::Arc;
use std::sync::atomic::{AtomicU64, Ordering};

use super::instance::Instance;
use crate::ffi::{self, Api, Binary, LogSink};
use crate::model::{FmiVersion, Interface, ModelDescription};
use crate::{Error, Result};

/// A directory removed (with everything in it) when dropped.
#[derive(Debug)]
pub(crate) struct TempDir(PathBuf);

impl Drop for TempDir {
    fn drop(&mut self) {
        let _ = std::fs::remove_dir_all(&self.0);
    }
}

/// The platform directory inside `binaries/` for this machine.
fn platform_dir(version: FmiVersion) -> &'static str {
    match (version, std::env::consts::ARCH) {
        (FmiVersion::V2, "x86_64") => "linux64",
        (FmiVersion::V2, "x86") => "linux32",
        (FmiVersion::V3, "x86_64") => "x86_64-linux",
        (FmiVersion::V3, "x86") => "x86-linux",
        (_, "aarch64") => "aarch64-linux",
        _ => "unsupported-platform",
    }
}

/// The ELF machine number of this architecture.
fn elf_machine() -> Option<u16> {
    match std::env::consts::ARCH {
        "x86_64" => Some(62),
        "x86" => Some(3),
        "aarch64" => Some(183),
        _ => None,
    }
}

/// Checks that `path` is an ELF shared library for this machine before the
/// dynamic loader sees it (a Windows DLL or an ARM binary gets a clear
/// message instead of the loader's).
fn check_platform(path: &Path) -> Result<()> {
    let mut head = [0u8; 20];
    let n = std::fs::File::open(path)
        .and_then(|mut f| f.read(&mut head))
        .map_err(|e| Error::Io {
            path: path.to_path_buf(),
            message: e.to_string(),
        })?;
    let wrong = |what: String| Error::WrongPlatform {
        path: path.to_path_buf(),
        what,
    };
    if n < 20 || &head[..4] != b"\x7fELF" {
        if head.starts_with(b"MZ") {
            return Err(wrong("it is a Windows DLL".into()));
        }
        if head.starts_with(&[0xcf, 0xfa, 0xed, 0xfe]) {
            return Err(wrong("it is a macOS Mach-O library".into()));
        }
        return Err(wrong("it is not an ELF file".into()));
    }
    let bits64 = head[4] == 2;
    let machine = u16::from_le_bytes([head[18], head[19]]);
    if Some(machine) != elf_machine() || bits64 != cfg!(target_pointer_width = "64") {
        return Err(wrong(format!(
            "ELF machine {machine}, {}-bit; this machine is {} ({}-bit)",
            if bits64 { 64 } else { 32 },
            std::env::consts::ARCH,
            if cfg!(target_pointer_width = "64") {
                64
            } else {
                32
            }
        )));
    }
    Ok(())
}

/// An unpacked FMU: its description and where its files are.
#[derive(Debug)]
pub struct Fmu {
    /// The `.fmu` file.
    pub path: PathBuf,
    /// Its `modelDescription.xml`.
    pub model: ModelDescription,
    /// The platforms under `binaries/`.
    pub platforms: Vec<String>,
    dir: Arc<TempDir>,
    binary: Option<Arc<Binary>>,
    interface: Option<Interface>,
}

static UNPACKED: AtomicU64 = AtomicU64::new(0);

impl Fmu {
    /// Unpacks `path` into a private temporary directory and reads its
    /// description, without loading any code.
    ///
    /// # Errors
    /// Not a zip, no `modelDescription.xml`, a description that does not
    /// parse, neither co-simulation nor model exchange.
    pub fn open(path: &Path) -> Result<Self> {
        let io = |e: std::io::Error| Error::Io {
            path: path.to_path_buf(),
            message: e.to_string(),
        };
        let mut file = std::fs::File::open(path).map_err(io)?;
        let mut magic = [0u8; 4];
        let n = file.read(&mut magic).map_err(io)?;
        if n < 4 || magic != *b"PK\x03\x04" {
            return Err(Error::NotZip {
                path: path.to_path_buf(),
                magic: magic[..n]
                    .iter()
                    .map(|b| format!("{b:02x}"))
                    .collect::<Vec<_>>()
                    .join(" "),
            });
        }
        let file = std::fs::File::open(path).map_err(io)?;
        let mut zip = zip::ZipArchive::new(file).map_err(|e| Error::Io {
            path: path.to_path_buf(),
            message: format!("not a readable zip archive: {e}"),
        })?;
        let dir = TempDir(std::env::temp_dir().join(format!(
            "trocar-fmu-{}-{}",
            std::process::id(),
            UNPACKED.fetch_add(1, Ordering::Relaxed)
        )));
        let _ = std::fs::remove_dir_all(&dir.0);
        std::fs::create_dir_all(&dir.0).map_err(io)?;
        // A corrupt or hostile archive must not fill the disk.
        const LIMIT: u64 = 4 << 30;
        let mut total: u64 = 0;
        for i in 0..zip.len() {
            total = total.saturating_add(zip.by_index_raw(i).map(|e| e.size()).unwrap_or(0));
        }
        if total > LIMIT {
            return Err(Error::Io {
                path: path.to_path_buf(),
                message: format!(
                    "the archive unpacks to {:.1} GiB, more than trocar's limit of 4 GiB; refusing it",
                    total as f64 / f64::from(1u32 << 30)
                ),
            });
        }
        let mut names = Vec::new();
        for i in 0..zip.len() {
            let mut entry = zip.by_index(i).map_err(|e| Error::Io {
                path: path.to_path_buf(),
                message: format!("zip entry {i}: {e}"),
            })?;
            // An entry that would land outside the directory ("../x",
            // absolute paths) is skipped, never written.
            let Some(rel) = entry.enclosed_name() else {
                continue;
            };
            names.push(rel.display().to_string());
            let out = dir.0.join(&rel);
            if entry.is_dir() {
                std::fs::create_dir_all(&out).map_err(io)?;
                continue;
            }
            if let Some(parent) = out.parent() {
                std::fs::create_dir_all(parent).map_err(io)?;
            }
            let mut f = std::fs::File::create(&out).map_err(io)?;
            std::io::copy(&mut entry, &mut f).map_err(io)?;
        }
        let md_path = dir.0.join("modelDescription.xml");
        let xml = match std::fs::read_to_string(&md_path) {
            Ok(x) => x,
            Err(_) => {
                return Err(Error::NoModelDescription {
                    path: path.to_path_buf(),
                    found: names.iter().take(6).cloned().collect::<Vec<_>>().join(", "),
                });
            }
        };
        let model = ModelDescription::parse(&xml).map_err(|e| match e {
            Error::ModelDescription(m) => {
                Error::ModelDescription(format!("{}: {m}", path.display()))
            }
            e => e,
        })?;
        if model.default_interface().is_none() {
            return Err(Error::NoInterface {
                model: model.model_name.clone(),
                scheduled: model.scheduled_execution.is_some(),
            });
        }
        let mut platforms: Vec<String> = std::fs::read_dir(dir.0.join("binaries"))
            .map(|rd| {
                rd.filter_map(|e| e.ok())
                    .filter(|e| e.path().is_dir())
                    .map(|e| e.file_name().to_string_lossy().into_owned())
                    .collect()
            })
            .unwrap_or_default();
        platforms.sort();
        Ok(Self {
            path: path.to_path_buf(),
            model,
            platforms,
            dir: Arc::new(dir),
            binary: None,
            interface: None,
        })
    }

    /// Opens and loads: [`Fmu::open`] then [`Fmu::load`].
    ///
    /// # Errors
    /// Those of both.
    pub fn open_and_load(path: &Path) -> Result<Self> {
        let mut f = Self::open(path)?;
        f.load()?;
        Ok(f)
    }

    /// The binary's path for this platform and the loaded (else the
    /// default) interface, inside the unpacked FMU.
    #[must_use]
    pub fn binary_path(&self) -> PathBuf {
        self.binary_path_for(self.interface.or(self.model.default_interface()))
    }

    fn binary_path_for(&self, interface: Option<Interface>) -> PathBuf {
        let id = match interface {
            Some(Interface::CoSimulation) => self
                .model
                .co_simulation
                .as_ref()
                .map_or("", |c| c.model_identifier.as_str()),
            Some(Interface::ModelExchange) => self
                .model
                .model_exchange
                .as_ref()
                .map_or("", |m| m.model_identifier.as_str()),
            None => "",
        };
        self.dir
            .0
            .join("binaries")
            .join(platform_dir(self.model.fmi_version))
            .join(format!("{id}{}", std::env::consts::DLL_SUFFIX))
    }

    /// The unpacked `resources/` directory (it may not exist).
    #[must_use]
    pub fn resources(&self) -> PathBuf {
        self.dir.0.join("resources")
    }

    /// Loads the binary for this platform and checks that it exports every
    /// function trocar calls. Nothing of the FMU runs but the library's
    /// initialisers.
    ///
    /// # Errors
    /// No binary for this platform, a binary of another platform, the
    /// loader's refusal, a missing function.
    pub fn load(&mut self) -> Result<()> {
        if self.binary.is_some() {
            return Ok(());
        }
        match self.model.default_interface() {
            Some(i) => self.load_interface(i),
            None => Err(Error::NoInterface {
                model: self.model.model_name.clone(),
                scheduled: self.model.scheduled_execution.is_some(),
            }),
        }
    }

    /// The interface the binary was loaded for, if it is loaded.
    #[must_use]
    pub fn interface(&self) -> Option<Interface> {
        self.binary.as_ref().and(self.interface)
    }

    /// Loads the binary for `interface` (replacing one loaded for the
    /// other; instances made before keep theirs).
    ///
    /// # Errors
    /// The FMU lacks that interface, or those of [`Fmu::load`].
    pub fn load_interface(&mut self, interface: Interface) -> Result<()> {
        if self.binary.is_some() && self.interface == Some(interface) {
            return Ok(());
        }
        let has = match interface {
            Interface::CoSimulation => self.model.co_simulation.is_some(),
            Interface::ModelExchange => self.model.model_exchange.is_some(),
        };
        if !has {
            return Err(Error::NoSuchInterface {
                model: self.model.model_name.clone(),
                interface: interface.as_str(),
            });
        }
        let bin = self.binary_path_for(Some(interface));
        if !bin.is_file() {
            let inside = bin
                .strip_prefix(&self.dir.0)
                .unwrap_or(&bin)
                .display()
                .to_string();
            return Err(Error::NoBinary {
                model: self.model.model_name.clone(),
                expected: inside,
                found: self.platforms.join(", "),
            });
        }
        check_platform(&bin)?;
        let version = match self.model.fmi_version {
            FmiVersion::V2 => 2,
            FmiVersion::V3 => 3,
        };
        self.binary = Some(Arc::new(Binary::load(&bin, version, interface)?));
        self.interface = Some(interface);
        Ok(())
    }

    /// The version string the loaded binary reports ("2.0", "3.0"), or
    /// `None` before [`Fmu::load`].
    #[must_use]
    pub fn binary_version(&self) -> Option<String> {
        self.binary.as_ref().map(|b| b.version_string())
    }

    /// Instantiates the loaded interface with trocar's logger.
    ///
    /// # Errors
    /// Not loaded yet, or the FMU returned null (its messages included).
    pub fn instantiate(&self, name: &str) -> Result<Instance> {
        let binary = self.binary.clone().ok_or_else(|| Error::Failed {
            instance: name.to_string(),
            cause: "the binary is not loaded (call Fmu::load)".into(),
        })?;
        let cname = CString::new(name)
            .map_err(|_| Error::Value(format!("instance name {name:?} contains NUL")))?;
        let guid = CString::new(self.model.guid.as_str())
            .map_err(|_| Error::ModelDescription("the guid contains NUL".into()))?;
        let log = Box::new(LogSink {
            instance: name.to_string(),
            ..LogSink::default()
        });
        let resources = self.resources();
        let interface = self.interface.unwrap_or(Interface::CoSimulation);
        let mut inst = Instance {
            binary,
            raw: std::ptr::null_mut(),
            name: name.to_string(),
            log,
            env2: None,
            callbacks2: None,
            interface,
            failed: None,
            fatal: false,
            _dir: Arc::clone(&self.dir),
        };
        match inst.binary.api {
            Api::V2(a) => {
                let uri = CString::new(file_uri(&resources))
                    .map_err(|_| Error::Value("the resource path contains NUL".into()))?;
                let env = Box::new(ffi::Fmi2LogEnv::new(&inst.log));
                let callbacks = Box::new(ffi::Fmi2CallbackFunctions {
                    logger: Some(ffi::trocar_fmi2_logger),
                    allocate_memory: Some(ffi::fmi2_calloc),
                    free_memory: Some(ffi::fmi2_free),
                    step_finished: None,
                    component_environment: std::ptr::from_ref(env.as_ref()).cast_mut().cast(),
                });
                // SAFETY: every pointer is valid for the call; the
                // callbacks struct and its environment are boxed and kept
                // in the instance until after fmi2FreeInstance (FMUs may
                // keep the pointer).
                inst.raw = unsafe {
                    (a.instantiate)(
                        cname.as_ptr(),
                        if interface == Interface::CoSimulation {
                            ffi::FMI2_COSIMULATION
                        } else {
                            ffi::exchange::FMI2_MODEL_EXCHANGE
                        },
                        guid.as_ptr(),
                        uri.as_ptr(),
                        std::ptr::from_ref(callbacks.as_ref()),
                        ffi::FMI2_FALSE,
                        ffi::FMI2_TRUE,
                    )
                };
                inst.env2 = Some(env);
                inst.callbacks2 = Some(callbacks);
            }
            Api::V3(a) => {
                let mut dir = resources.display().to_string();
                if !dir.ends_with('/') {
                    dir.push('/');
                }
                let dir = CString::new(dir)
                    .map_err(|_| Error::Value("the resource path contains NUL".into()))?;
                let env = std::ptr::from_ref(inst.log.as_ref()).cast_mut().cast();
                inst.raw = match (a.cs, a.me) {
                    // SAFETY: valid strings for the call; the environment
                    // is the boxed LogSink the instance keeps until after
                    // free.
                    (Some(cs), _) => unsafe {
                        (cs.instantiate)(
                            cname.as_ptr(),
                            guid.as_ptr(),
                            dir.as_ptr(),
                            false,
                            true,
                            false,
                            false,
                            std::ptr::null(),
                            0,
                            env,
                            Some(ffi::fmi3_logger),
                            None,
                        )
                    },
                    // SAFETY: as above.
                    (None, Some(me)) => unsafe {
                        (me.instantiate)(
                            cname.as_ptr(),
                            guid.as_ptr(),
                            dir.as_ptr(),
                            false,
                            true,
                            env,
                            Some(ffi::fmi3_logger),
                        )
                    },
                    (None, None) => std::ptr::null_mut(),
                };
            }
        }
        if inst.raw.is_null() {
            return Err(Error::Instantiate {
                instance: name.to_string(),
                messages: inst.log.take_recent(),
            });
        }
        Ok(inst)
    }
}

/// `file://` URI of a directory, percent-encoded (RFC 3986 path characters
/// kept).
fn file_uri(p: &Path) -> String {
    let mut s = String::from("file://");
    for b in p.display().to_string().bytes() {
        if b.is_ascii_alphanumeric() || b"/-._~!$&'()*+,;=:@".contains(&b) {
            s.push(char::from(b));
        } else {
            s.push_str(&format!("%{b:02X}"));
        }
    }
    s
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn file_uris_are_percent_encoded() {
        assert_eq!(
            file_uri(Path::new("/tmp/a b/r%s")),
            "file:///tmp/a%20b/r%25s"
        );
        assert_eq!(
            file_uri(Path::new("/x/résumé")),
            "file:///x/r%C3%A9sum%C3%A9"
        );
    }
}
