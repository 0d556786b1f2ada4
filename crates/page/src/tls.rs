//! TLS for the page (`--tls-cert FILE --tls-key FILE`, PEM): rustls with the ring
//! provider, TLS 1.2 and 1.3, HTTP/1.1. The certificate is the site's (from the mine's
//! certificate authority, or self-signed for a trial); the page does not make one.

use std::path::Path;
use std::sync::Arc;

use anyhow::{bail, Context, Result};
use rustls_pki_types::pem::PemObject;
use rustls_pki_types::{CertificateDer, PrivateKeyDer};

/// A server configuration from a PEM certificate chain and its PEM private key.
pub fn load(cert: &Path, key: &Path) -> Result<Arc<rustls::ServerConfig>> {
    let chain: Vec<CertificateDer<'static>> = CertificateDer::pem_file_iter(cert)
        .with_context(|| format!("--tls-cert {}: cannot read it", cert.display()))?
        .collect::<Result<_, _>>()
        .with_context(|| format!("--tls-cert {}: not a PEM certificate chain", cert.display()))?;
    if chain.is_empty() {
        bail!(
            "--tls-cert {}: no CERTIFICATE block (expected PEM: -----BEGIN CERTIFICATE-----)",
            cert.display()
        );
    }
    let key = PrivateKeyDer::from_pem_file(key).with_context(|| {
        format!(
            "--tls-key {}: no PEM private key (expected -----BEGIN PRIVATE KEY----- or an RSA/EC key)",
            key.display()
        )
    })?;
    // rustls marks ring's provider deprecated for its lack of post-quantum key exchange;
    // aws-lc-rs, which has it, needs cmake and a long C build on every CI run.
    #[allow(deprecated)]
    let provider = Arc::new(rustls::crypto::ring::default_provider());
    let mut cfg = rustls::ServerConfig::builder_with_provider(provider)
        .with_safe_default_protocol_versions()
        .context("TLS versions")?
        .with_no_client_auth()
        .with_single_cert(chain, key)
        .with_context(|| {
            format!(
                "--tls-cert {} and --tls-key: the key does not fit the certificate, or is of a kind rustls cannot use",
                cert.display()
            )
        })?;
    cfg.alpn_protocols = vec![b"http/1.1".to_vec()];
    Ok(Arc::new(cfg))
}
