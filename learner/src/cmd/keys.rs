//! `ganglion-learner keys`: the certificates of a run's mutual-TLS link, one folder per role.
//!
//! ```text
//! DIR/ca.pem                                 the run's CA certificate
//! DIR/learner/{ca.pem,cert.pem,key.pem}      for `train --listen tls/… --tls DIR/learner`
//! DIR/actor-K/{ca.pem,cert.pem,key.pem}      for `ganglion-actor --tls DIR/actor-K`
//! ```
//!
//! Each folder holds only its own private key (mode 0600), so no actor host holds the
//! learner's key or the CA's. The CA's key is written only to `--ca-key FILE`; given an existing
//! FILE, the CA is read back and only the missing folders are made (more actors later).

use anyhow::Context;
use ganglion_common::knob::cmd::{KEY_ACTORS, KEY_DAYS};
use rcgen::{
    BasicConstraints, CertificateParams, DistinguishedName, DnType, ExtendedKeyUsagePurpose, IsCa,
    Issuer, KeyPair, KeyUsagePurpose, PublicKeyData,
};
use std::io::Write;
use std::os::unix::fs::OpenOptionsExt;
use std::path::{Path, PathBuf};

#[derive(clap::Args, Debug)]
pub struct KeysArgs {
    /// Folder to write the certificates into (created; existing role folders are kept).
    #[arg(long, value_name = "DIR")]
    pub out: PathBuf,
    /// Actor folders to make: DIR/actor-0 … DIR/actor-(N-1).
    #[arg(long, default_value_t = 2, value_parser = crate::cli::ranged("--actors", KEY_ACTORS))]
    pub actors: usize,
    /// A name or IP address actors reach the learner by (repeat for several). The learner's
    /// certificate names each, plus localhost, 127.0.0.1 and ::1, since actors check it.
    #[arg(long = "host", value_name = "NAME|IP")]
    pub hosts: Vec<String>,
    /// Keep the CA's private key in FILE (mode 0600), to mint more actors later. If FILE
    /// exists, the CA in DIR/ca.pem is read back with it and only missing folders are made.
    /// Without it the CA's key is never written.
    #[arg(long, value_name = "FILE")]
    pub ca_key: Option<PathBuf>,
    /// Days the certificates are valid.
    #[arg(long, default_value_t = 365, value_parser = crate::cli::ranged("--days", KEY_DAYS))]
    pub days: u32,
}

/// The names the learner's certificate always holds: actors on the learner's own host.
const LOCAL_NAMES: [&str; 3] = ["localhost", "127.0.0.1", "::1"];

pub fn run(a: KeysArgs) -> anyhow::Result<()> {
    std::fs::create_dir_all(&a.out)
        .with_context(|| format!("--out {}: cannot create it", a.out.display()))?;
    let ca_pem = a.out.join("ca.pem");
    let (ca_cert, issuer) = match &a.ca_key {
        Some(f) if f.exists() => read_ca(&ca_pem, f)?,
        _ if ca_pem.exists() => anyhow::bail!(
            "--out {}: it holds a CA already; give --ca-key FILE with that CA's key to add folders, or choose another --out",
            a.out.display()
        ),
        _ => {
            let (cert, issuer, key) = new_ca(a.days)?;
            write_public(&ca_pem, &cert)?;
            if let Some(f) = &a.ca_key {
                write_private(f, &key)?;
            }
            (cert, issuer)
        }
    };
    let mut names: Vec<String> = LOCAL_NAMES.iter().map(|s| s.to_string()).collect();
    for h in &a.hosts {
        if !names.contains(h) {
            names.push(h.clone());
        }
    }
    let mut made = Vec::new();
    let learner = Role {
        name: "learner".into(),
        sans: names.clone(),
        usage: ExtendedKeyUsagePurpose::ServerAuth,
    };
    let roles = std::iter::once(learner).chain((0..a.actors).map(|k| Role {
        name: format!("actor-{k}"),
        sans: vec![format!("ganglion-actor-{k}")],
        usage: ExtendedKeyUsagePurpose::ClientAuth,
    }));
    for role in roles {
        let dir = a.out.join(&role.name);
        if dir.join("key.pem").exists() {
            if role.name == "learner" && !a.hosts.is_empty() {
                eprintln!(
                    "{} exists and is kept: its certificate keeps the names it has (--host applies to a new learner folder only)",
                    dir.display()
                );
            }
            continue;
        }
        role.write(&dir, &ca_cert, &issuer, a.days)?;
        made.push(role.name);
    }
    let d = a.out.display();
    eprintln!(
        "wrote {} ({}); the learner's certificate names {}",
        if made.is_empty() {
            "nothing new".to_string()
        } else {
            made.iter()
                .map(|m| format!("{d}/{m}"))
                .collect::<Vec<_>>()
                .join(", ")
        },
        match &a.ca_key {
            Some(f) => format!("the CA's key is in {}", f.display()),
            None => "the CA's key was not kept".into(),
        },
        names.join(", ")
    );
    eprintln!(
        "learner: train --listen tls/0.0.0.0:7447 --tls {d}/learner …; actor K: ganglion-actor --connect tls/HOST:7447 --tls {d}/actor-K --actor-id K (copy only {d}/actor-K to its host)"
    );
    Ok(())
}

/// One certificate folder: a role's name, the names its certificate holds, what it is for.
struct Role {
    name: String,
    sans: Vec<String>,
    usage: ExtendedKeyUsagePurpose,
}

impl Role {
    fn write(
        &self,
        dir: &Path,
        ca_cert: &str,
        issuer: &Issuer<'_, KeyPair>,
        days: u32,
    ) -> anyhow::Result<()> {
        let mut p = CertificateParams::new(self.sans.clone())
            .with_context(|| format!("--host: not a DNS name or IP address in {:?}", self.sans))?;
        p.distinguished_name = name(&format!("ganglion {}", self.name));
        p.key_usages = vec![KeyUsagePurpose::DigitalSignature];
        p.extended_key_usages = vec![self.usage.clone()];
        p.use_authority_key_identifier_extension = true;
        validity(&mut p, days);
        let key = KeyPair::generate().context("cannot generate a key")?;
        let cert = p
            .signed_by(&key, issuer)
            .with_context(|| format!("cannot sign the {} certificate", self.name))?;
        std::fs::create_dir_all(dir).with_context(|| format!("cannot create {}", dir.display()))?;
        write_public(&dir.join("ca.pem"), ca_cert)?;
        write_public(&dir.join("cert.pem"), &cert.pem())?;
        write_private(&dir.join("key.pem"), &key.serialize_pem())
    }
}

fn name(cn: &str) -> DistinguishedName {
    let mut dn = DistinguishedName::new();
    dn.push(DnType::CommonName, cn);
    dn
}

fn validity(p: &mut CertificateParams, days: u32) {
    let now = time::OffsetDateTime::now_utc();
    // An hour of slack for clocks of other hosts that run behind.
    p.not_before = now - time::Duration::hours(1);
    p.not_after = now + time::Duration::days(i64::from(days));
}

/// A new run CA: its certificate (PEM), the issuer that signs with it, and its key (PEM).
fn new_ca(days: u32) -> anyhow::Result<(String, Issuer<'static, KeyPair>, String)> {
    let mut p = CertificateParams::default();
    p.distinguished_name = name("ganglion run CA");
    p.is_ca = IsCa::Ca(BasicConstraints::Constrained(0));
    p.key_usages = vec![KeyUsagePurpose::KeyCertSign, KeyUsagePurpose::CrlSign];
    validity(&mut p, days);
    let key = KeyPair::generate().context("cannot generate the CA's key")?;
    let cert = p.self_signed(&key).context("cannot sign the CA")?;
    let key_pem = key.serialize_pem();
    Ok((cert.pem(), Issuer::new(p, key), key_pem))
}

/// The CA of `ca_pem`, signing with the key in `key_file`.
fn read_ca(ca_pem: &Path, key_file: &Path) -> anyhow::Result<(String, Issuer<'static, KeyPair>)> {
    let cert = std::fs::read_to_string(ca_pem).with_context(|| {
        format!(
            "{}: cannot read the CA certificate that --ca-key belongs to",
            ca_pem.display()
        )
    })?;
    let key_text = std::fs::read_to_string(key_file)
        .with_context(|| format!("--ca-key {}: cannot read it", key_file.display()))?;
    let key = KeyPair::from_pem(&key_text)
        .with_context(|| format!("--ca-key {}: not a PEM private key", key_file.display()))?;
    let (_, pem) = x509_parser::pem::parse_x509_pem(cert.as_bytes())
        .map_err(|e| anyhow::anyhow!("{}: not a PEM certificate: {e}", ca_pem.display()))?;
    let parsed = pem
        .parse_x509()
        .map_err(|e| anyhow::anyhow!("{}: not a certificate: {e}", ca_pem.display()))?;
    anyhow::ensure!(
        parsed.public_key().raw == key.subject_public_key_info().as_slice(),
        "--ca-key {}: not the key of the CA in {}",
        key_file.display(),
        ca_pem.display()
    );
    let issuer = Issuer::from_ca_cert_pem(&cert, key)
        .with_context(|| format!("{}: not a PEM certificate", ca_pem.display()))?;
    Ok((cert, issuer))
}

fn write_public(path: &Path, pem: &str) -> anyhow::Result<()> {
    std::fs::write(path, pem).with_context(|| format!("cannot write {}", path.display()))
}

/// Writes a private key readable by its owner only (0600 from its creation on).
fn write_private(path: &Path, pem: &str) -> anyhow::Result<()> {
    let mut f = std::fs::OpenOptions::new()
        .write(true)
        .create_new(true)
        .mode(0o600)
        .open(path)
        .with_context(|| {
            format!(
                "cannot create {} (an existing key is never overwritten)",
                path.display()
            )
        })?;
    f.write_all(pem.as_bytes())
        .and_then(|()| f.sync_all())
        .with_context(|| format!("cannot write {}", path.display()))
}
