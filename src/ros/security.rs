//! SROS2: DDS Security as ROS 2 sets it up, for the node's participant.
//!
//! ROS 2 turns security on per process from the environment, and each
//! node finds its enclave, a directory of a keystore, by name:
//!
//! - `ROS_SECURITY_ENABLE=true` turns it on (any other value leaves it off);
//! - `ROS_SECURITY_KEYSTORE` is the keystore; the enclave `/a/b` is its
//!   directory `enclaves/a/b`;
//! - the enclave is `--ros-args --enclave /name`, else
//!   `ROS_SECURITY_ENCLAVE_OVERRIDE`, else the node's fully qualified name;
//! - `ROS_SECURITY_STRATEGY=Enforce` refuses to start without a valid
//!   enclave; anything else (ROS's default, Permissive) falls back to an
//!   unsecured participant with a warning.
//!
//! An enclave holds the files of DDS Security's builtin plugins under
//! SROS2's names: `identity_ca.cert.pem`, `cert.pem`, `key.pem`,
//! `permissions_ca.cert.pem`, `governance.p7s`, `permissions.p7s`. RustDDS
//! reads them itself; [`open_enclave`] checks them first, so that a bad
//! enclave is refused naming the file and the reason (missing, not PEM,
//! expired, from another CA, a key that is not the certificate's, a
//! signature the permissions CA did not make), and it reads what the
//! governance protects for the start-up log.

use std::path::{Path, PathBuf};

use openssl::asn1::Asn1Time;
use openssl::pkcs7::{Pkcs7, Pkcs7Flags};
use openssl::pkey::PKey;
use openssl::stack::Stack;
use openssl::x509::store::X509StoreBuilder;
use openssl::x509::X509;

/// The enclave's files, SROS2's names.
pub const IDENTITY_CA: &str = "identity_ca.cert.pem";
/// The participant's certificate.
pub const CERTIFICATE: &str = "cert.pem";
/// The participant's private key.
pub const PRIVATE_KEY: &str = "key.pem";
/// The CA that signs governance and permissions.
pub const PERMISSIONS_CA: &str = "permissions_ca.cert.pem";
/// The domain's governance, S/MIME signed.
pub const GOVERNANCE: &str = "governance.p7s";
/// The participant's permissions, S/MIME signed.
pub const PERMISSIONS: &str = "permissions.p7s";

/// What to do when the enclave cannot be used.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Strategy {
    /// Refuse to start.
    Enforce,
    /// Start unsecured, with a warning.
    Permissive,
}

/// What the environment and the arguments ask for.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct Request {
    /// ROS_SECURITY_KEYSTORE.
    pub keystore: PathBuf,
    /// The enclave's name, absolute (`/flexcrank`).
    pub enclave: String,
    /// ROS_SECURITY_STRATEGY.
    pub strategy: Strategy,
}

impl Request {
    /// The enclave's directory in the keystore.
    pub fn dir(&self) -> PathBuf {
        let mut d = self.keystore.join("enclaves");
        for part in self.enclave.split('/').filter(|p| !p.is_empty()) {
            d.push(part);
        }
        d
    }
}

/// Why security could not be set up.
#[derive(Debug, thiserror::Error)]
pub enum SecurityError {
    /// Enabled without a keystore.
    #[error("ROS_SECURITY_ENABLE=true needs ROS_SECURITY_KEYSTORE (the keystore directory)")]
    NoKeystore,
    /// An enclave name that is not absolute or has empty parts.
    #[error("enclave `{0}` is not an absolute name like /flexcrank")]
    BadName(String),
    /// A file of the enclave is not there or cannot be read.
    #[error("{}: cannot read it: {source}", file.display())]
    Unreadable {
        /// The file.
        file: PathBuf,
        /// The cause.
        source: std::io::Error,
    },
    /// A file of the enclave is not what it should be.
    #[error("{}: {reason}", file.display())]
    Invalid {
        /// The file.
        file: PathBuf,
        /// What is wrong with it.
        reason: String,
    },
}

/// The security an enclave gives, as the start-up log reports it.
#[derive(Debug, Clone, PartialEq)]
pub struct Enclave {
    /// The enclave's name.
    pub name: String,
    /// Its directory.
    pub dir: PathBuf,
    /// The certificate's subject, e.g. `CN=/flexcrank`.
    pub subject: String,
    /// The certificate's end of validity, as openssl prints it.
    pub not_after: String,
    /// Days until then.
    pub days_left: i32,
    /// What the governance protects.
    pub governance: Governance,
}

/// The governance's protection kinds (NONE, SIGN, ENCRYPT, ...), of the
/// domain and of its first topic rule.
#[derive(Debug, Clone, PartialEq, Eq, Default)]
pub struct Governance {
    /// allow_unauthenticated_participants.
    pub allow_unauthenticated: String,
    /// enable_join_access_control.
    pub join_access_control: String,
    /// discovery_protection_kind.
    pub discovery: String,
    /// liveliness_protection_kind.
    pub liveliness: String,
    /// rtps_protection_kind.
    pub rtps: String,
    /// The topic rule's metadata_protection_kind (the submessages).
    pub metadata: String,
    /// The topic rule's data_protection_kind (the serialized payload).
    pub data: String,
    /// The topic rule's enable_discovery_protection.
    pub topic_discovery: String,
}

impl Governance {
    /// Whether the topics' payloads are protected on their own
    /// (data_protection_kind ENCRYPT or SIGN), the path on which RustDDS
    /// 0.15.1 readers drop payloads whose length is not a multiple of 4.
    pub fn protects_payloads(&self) -> bool {
        self.data == "ENCRYPT" || self.data == "SIGN"
    }

    /// One line for the log.
    pub fn summary(&self) -> String {
        format!(
            "discovery {}, liveliness {}, RTPS messages {}, topics' submessages {}, payloads {}; \
             topic discovery protected: {}; unauthenticated participants allowed: {}",
            self.discovery,
            self.liveliness,
            self.rtps,
            self.metadata,
            self.data,
            self.topic_discovery,
            self.allow_unauthenticated
        )
    }
}

/// The security the environment asks for: `None` where
/// ROS_SECURITY_ENABLE is not `true`. `env` reads a variable; `enclave`
/// is `--enclave`'s value; `fqn` the node's fully qualified name.
///
/// # Errors
/// [`SecurityError::NoKeystore`], [`SecurityError::BadName`].
pub fn request(
    env: &dyn Fn(&str) -> Option<String>,
    enclave: Option<&str>,
    fqn: &str,
) -> Result<Option<Request>, SecurityError> {
    if env("ROS_SECURITY_ENABLE").as_deref().map(str::trim) != Some("true") {
        return Ok(None);
    }
    let keystore = env("ROS_SECURITY_KEYSTORE")
        .filter(|k| !k.trim().is_empty())
        .ok_or(SecurityError::NoKeystore)?;
    let name = enclave
        .map(str::to_string)
        .or_else(|| env("ROS_SECURITY_ENCLAVE_OVERRIDE").filter(|e| !e.trim().is_empty()))
        .unwrap_or_else(|| fqn.to_string());
    let name = name.trim().to_string();
    let empty_part = name != "/" && name.split('/').skip(1).any(str::is_empty);
    if !name.starts_with('/') || empty_part {
        return Err(SecurityError::BadName(name));
    }
    let strategy = match env("ROS_SECURITY_STRATEGY").as_deref().map(str::trim) {
        Some("Enforce") => Strategy::Enforce,
        _ => Strategy::Permissive,
    };
    Ok(Some(Request {
        keystore: PathBuf::from(keystore.trim()),
        enclave: name,
        strategy,
    }))
}

fn read(dir: &Path, name: &str) -> Result<(PathBuf, Vec<u8>), SecurityError> {
    let file = dir.join(name);
    match std::fs::read(&file) {
        Ok(b) => Ok((file, b)),
        Err(source) => Err(SecurityError::Unreadable { file, source }),
    }
}

fn invalid(file: &Path, reason: impl Into<String>) -> SecurityError {
    SecurityError::Invalid {
        file: file.to_path_buf(),
        reason: reason.into(),
    }
}

fn certificate(dir: &Path, name: &str) -> Result<(PathBuf, X509), SecurityError> {
    let (file, bytes) = read(dir, name)?;
    let cert = X509::from_pem(&bytes)
        .map_err(|e| invalid(&file, format!("not a PEM X.509 certificate ({e})")))?;
    Ok((file, cert))
}

fn subject(cert: &X509) -> String {
    cert.subject_name()
        .entries()
        .map(|e| {
            let key = e.object().nid().short_name().unwrap_or("?");
            let value = String::from_utf8_lossy(e.data().as_slice());
            format!("{key}={value}")
        })
        .collect::<Vec<_>>()
        .join(", ")
}

/// Checks the enclave of `request` and reads what it gives.
///
/// # Errors
/// [`SecurityError`] naming the file at fault and why.
pub fn open_enclave(request: &Request) -> Result<Enclave, SecurityError> {
    let dir = request.dir();
    if !dir.is_dir() {
        return Err(SecurityError::Unreadable {
            file: dir.clone(),
            source: std::io::Error::new(
                std::io::ErrorKind::NotFound,
                format!("no enclave {} in keystore", request.enclave),
            ),
        });
    }
    let (ca_file, identity_ca) = certificate(&dir, IDENTITY_CA)?;
    let (cert_file, cert) = certificate(&dir, CERTIFICATE)?;
    let now = Asn1Time::days_from_now(0).map_err(|e| invalid(&cert_file, e.to_string()))?;
    for (file, c) in [(&ca_file, &identity_ca), (&cert_file, &cert)] {
        if c.not_after() < now {
            return Err(invalid(file, format!("expired on {}", c.not_after())));
        }
        if c.not_before() > now {
            return Err(invalid(
                file,
                format!("not valid before {}", c.not_before()),
            ));
        }
    }
    let ca_key = identity_ca
        .public_key()
        .map_err(|e| invalid(&ca_file, format!("no usable public key ({e})")))?;
    if !cert.verify(&ca_key).unwrap_or(false) {
        return Err(invalid(
            &cert_file,
            format!(
                "not signed by the identity CA {} ({}): a certificate of another CA",
                ca_file.display(),
                subject(&identity_ca)
            ),
        ));
    }
    let (key_file, key_pem) = read(&dir, PRIVATE_KEY)?;
    let key = PKey::private_key_from_pem(&key_pem)
        .map_err(|e| invalid(&key_file, format!("not a PEM private key ({e})")))?;
    let cert_key = cert
        .public_key()
        .map_err(|e| invalid(&cert_file, format!("no usable public key ({e})")))?;
    if !key.public_eq(&cert_key) {
        return Err(invalid(
            &key_file,
            format!("not the key of {}", cert_file.display()),
        ));
    }
    let (pca_file, permissions_ca) = certificate(&dir, PERMISSIONS_CA)?;
    let governance = signed(&dir, GOVERNANCE, &pca_file, &permissions_ca)?;
    signed(&dir, PERMISSIONS, &pca_file, &permissions_ca)?;
    let days_left = now
        .diff(cert.not_after())
        .map(|d| d.days)
        .unwrap_or_default();
    Ok(Enclave {
        name: request.enclave.clone(),
        dir,
        subject: subject(&cert),
        not_after: cert.not_after().to_string(),
        days_left,
        governance: parse_governance(&String::from_utf8_lossy(&governance)),
    })
}

/// The content of an S/MIME document signed by the permissions CA.
fn signed(dir: &Path, name: &str, ca_file: &Path, ca: &X509) -> Result<Vec<u8>, SecurityError> {
    let (file, bytes) = read(dir, name)?;
    let (p7, content) = Pkcs7::from_smime(&bytes)
        .map_err(|e| invalid(&file, format!("not an S/MIME signed document ({e})")))?;
    let mut store = X509StoreBuilder::new().map_err(|e| invalid(&file, e.to_string()))?;
    store
        .add_cert(ca.clone())
        .map_err(|e| invalid(ca_file, e.to_string()))?;
    let store = store.build();
    let certs = Stack::new().map_err(|e| invalid(&file, e.to_string()))?;
    let mut out = Vec::new();
    p7.verify(
        &certs,
        &store,
        content.as_deref(),
        Some(&mut out),
        Pkcs7Flags::TEXT,
    )
    .map_err(|_| {
        invalid(
            &file,
            format!(
                "its signature does not verify against the permissions CA {} ({})",
                ca_file.display(),
                subject(ca)
            ),
        )
    })?;
    Ok(out)
}

/// The text of the first `<tag>…</tag>` at or after `from`.
fn element<'a>(xml: &'a str, tag: &str, from: usize) -> Option<&'a str> {
    let open = format!("<{tag}>");
    let start = xml[from..].find(&open)? + from + open.len();
    let end = xml[start..].find(&format!("</{tag}>"))? + start;
    Some(xml[start..end].trim())
}

/// The protection kinds of a governance document (its first domain rule
/// and that rule's first topic rule); "?" for what it does not say.
pub fn parse_governance(xml: &str) -> Governance {
    let get = |tag: &str, from: usize| element(xml, tag, from).unwrap_or("?").to_string();
    let topic = xml.find("<topic_rule>").unwrap_or(0);
    Governance {
        allow_unauthenticated: get("allow_unauthenticated_participants", 0),
        join_access_control: get("enable_join_access_control", 0),
        discovery: get("discovery_protection_kind", 0),
        liveliness: get("liveliness_protection_kind", 0),
        rtps: get("rtps_protection_kind", 0),
        metadata: get("metadata_protection_kind", topic),
        data: get("data_protection_kind", topic),
        topic_discovery: get("enable_discovery_protection", topic),
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn env_of<'a>(pairs: &'a [(&'a str, &'a str)]) -> impl Fn(&str) -> Option<String> + 'a {
        move |k| {
            pairs
                .iter()
                .find(|(n, _)| *n == k)
                .map(|(_, v)| v.to_string())
        }
    }

    /// ROS 2's rules: on only with ROS_SECURITY_ENABLE=true; the enclave
    /// from --enclave, then ROS_SECURITY_ENCLAVE_OVERRIDE, then the node's
    /// name; Enforce only when spelt so.
    #[test]
    fn the_environment_selects_the_enclave() {
        let off = env_of(&[("ROS_SECURITY_KEYSTORE", "/ks")]);
        assert_eq!(request(&off, None, "/flexcrank").unwrap(), None);
        let on = [
            ("ROS_SECURITY_ENABLE", "true"),
            ("ROS_SECURITY_KEYSTORE", "/ks"),
        ];
        let r = request(&env_of(&on), None, "/rig/flexcrank")
            .unwrap()
            .unwrap();
        assert_eq!(r.enclave, "/rig/flexcrank");
        assert_eq!(r.strategy, Strategy::Permissive);
        assert_eq!(r.dir(), PathBuf::from("/ks/enclaves/rig/flexcrank"));
        let more = [
            ("ROS_SECURITY_ENABLE", "true"),
            ("ROS_SECURITY_KEYSTORE", "/ks"),
            ("ROS_SECURITY_ENCLAVE_OVERRIDE", "/lab"),
            ("ROS_SECURITY_STRATEGY", "Enforce"),
        ];
        let r = request(&env_of(&more), None, "/flexcrank")
            .unwrap()
            .unwrap();
        assert_eq!(
            (r.enclave.as_str(), r.strategy),
            ("/lab", Strategy::Enforce)
        );
        let r = request(&env_of(&more), Some("/cli"), "/flexcrank")
            .unwrap()
            .unwrap();
        assert_eq!(r.enclave, "/cli");
        let none = [("ROS_SECURITY_ENABLE", "true")];
        assert!(matches!(
            request(&env_of(&none), None, "/flexcrank"),
            Err(SecurityError::NoKeystore)
        ));
        for bad in ["flexcrank", "/a//b"] {
            assert!(matches!(
                request(&env_of(&on), Some(bad), "/flexcrank"),
                Err(SecurityError::BadName(_))
            ));
        }
    }

    /// sros2's default governance, as `ros2 security create_keystore`
    /// writes it (policy/defaults/dds/governance.xml).
    #[test]
    fn governance_kinds_are_read() {
        let xml = "<dds><domain_access_rules><domain_rule><domains><id>0</id></domains>\
            <allow_unauthenticated_participants>false</allow_unauthenticated_participants>\
            <enable_join_access_control>true</enable_join_access_control>\
            <discovery_protection_kind>ENCRYPT</discovery_protection_kind>\
            <liveliness_protection_kind>ENCRYPT</liveliness_protection_kind>\
            <rtps_protection_kind>SIGN</rtps_protection_kind><topic_access_rules><topic_rule>\
            <topic_expression>*</topic_expression>\
            <enable_discovery_protection>true</enable_discovery_protection>\
            <metadata_protection_kind>ENCRYPT</metadata_protection_kind>\
            <data_protection_kind>ENCRYPT</data_protection_kind></topic_rule></topic_access_rules>\
            </domain_rule></domain_access_rules></dds>";
        let g = parse_governance(xml);
        assert_eq!(g.discovery, "ENCRYPT");
        assert_eq!(g.rtps, "SIGN");
        assert_eq!(g.metadata, "ENCRYPT");
        assert_eq!(g.data, "ENCRYPT");
        assert_eq!(g.topic_discovery, "true");
        assert_eq!(g.allow_unauthenticated, "false");
        assert_eq!(parse_governance("<dds/>").data, "?");
    }
}
