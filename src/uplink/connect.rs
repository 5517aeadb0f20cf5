//! Making the MQTT connection: where the queue lives, the TLS settings, the client's
//! options (login, keep-alive, last will), and what a connection error means (retried,
//! or said and not retried).

use std::path::{Path, PathBuf};
use std::sync::Arc;
use std::time::Duration;

use rumqttc::{
    ConnectReturnCode, ConnectionError, LastWill, MqttOptions, QoS, TlsConfiguration, Transport,
};

use super::{BrokerUrl, MAX_MESSAGE_BYTES, UplinkConfig};

/// Messages in flight (sent, not yet acknowledged) at most.
pub(super) const WINDOW: usize = 32;

/// Where a walker's queue lives: `DATA_DIR/uplink/TEAM/WALKER`.
pub fn queue_dir(data_dir: &Path, cfg: &UplinkConfig) -> PathBuf {
    data_dir.join("uplink").join(&cfg.team).join(&cfg.walker)
}

/// The TLS settings: the given CA (or the system's roots), and the client
/// certificate when there is one.
pub fn tls_client_config(cfg: &UplinkConfig) -> Result<rustls::ClientConfig, String> {
    use rustls_pki_types::pem::PemObject;
    use rustls_pki_types::{CertificateDer, PrivateKeyDer};
    let mut roots = rustls::RootCertStore::empty();
    if cfg.ca_file.is_empty() {
        let found = rustls_native_certs::load_native_certs();
        for c in found.certs {
            let _ = roots.add(c);
        }
        if roots.is_empty() {
            return Err(
                "no system CA certificates found: set uplink.ca_file to the broker's CA".into(),
            );
        }
    } else {
        let certs = CertificateDer::pem_file_iter(&cfg.ca_file)
            .map_err(|e| format!("uplink.ca_file {}: {e}", cfg.ca_file))?;
        for c in certs {
            let c = c.map_err(|e| format!("uplink.ca_file {}: {e}", cfg.ca_file))?;
            roots
                .add(c)
                .map_err(|e| format!("uplink.ca_file {}: {e}", cfg.ca_file))?;
        }
        if roots.is_empty() {
            return Err(format!(
                "uplink.ca_file {} holds no certificate",
                cfg.ca_file
            ));
        }
    }
    // ring: it builds anywhere Rust links (no cmake, unlike aws-lc). rustls marks it
    // deprecated for lacking post-quantum key exchange, which no broker needs yet.
    #[allow(deprecated)]
    let provider = Arc::new(rustls::crypto::ring::default_provider());
    let b = rustls::ClientConfig::builder_with_provider(provider)
        .with_safe_default_protocol_versions()
        .map_err(|e| e.to_string())?
        .with_root_certificates(roots);
    if cfg.client_cert.is_empty() {
        return Ok(b.with_no_client_auth());
    }
    let certs: Vec<CertificateDer<'static>> = CertificateDer::pem_file_iter(&cfg.client_cert)
        .and_then(|i| i.collect())
        .map_err(|e| format!("uplink.client_cert {}: {e}", cfg.client_cert))?;
    let key = PrivateKeyDer::from_pem_file(&cfg.client_key)
        .map_err(|e| format!("uplink.client_key {}: {e}", cfg.client_key))?;
    b.with_client_auth_cert(certs, key)
        .map_err(|e| format!("uplink.client_cert: {e}"))
}

/// The connection's options: client id, keep-alive, login, TLS, last will.
pub(super) fn options(
    cfg: &UplinkConfig,
    url: &BrokerUrl,
    will: &str,
) -> Result<MqttOptions, String> {
    let id = format!("pdr-{}-{}-{}", cfg.team, cfg.walker, std::process::id());
    let mut o = MqttOptions::new(id, url.host.clone(), url.port);
    o.set_keep_alive(Duration::from_secs_f64(cfg.keepalive_s.max(1.0)));
    o.set_clean_session(true);
    o.set_inflight(WINDOW as u16 + 4);
    // Room for any message a receiver takes (the queue drops larger ones): a message
    // the client refuses would be retried for ever.
    o.set_max_packet_size(1 << 16, 2 * MAX_MESSAGE_BYTES);
    o.set_last_will(LastWill::new(
        cfg.status_topic(),
        will.to_string(),
        QoS::AtLeastOnce,
        true,
    ));
    if let Some((u, p)) = url.credentials(cfg) {
        o.set_credentials(u, p);
    }
    if url.tls {
        let tls = tls_client_config(cfg)?;
        o.set_transport(Transport::tls_with_config(TlsConfiguration::Rustls(
            Arc::new(tls),
        )));
    }
    Ok(o)
}

/// Why a connection failed, in words, and whether trying again can help.
pub fn classify_error(e: &ConnectionError) -> (String, bool) {
    match e {
        ConnectionError::ConnectionRefused(code) => {
            let why = match code {
                ConnectReturnCode::BadUserNamePassword => {
                    "the broker refused the login: a wrong username or password (uplink.username, uplink.password)"
                }
                // Mosquitto answers a wrong password so.
                ConnectReturnCode::NotAuthorized => {
                    "the broker refused the login: a wrong username or password, or not authorised (uplink.username, uplink.password)"
                }
                ConnectReturnCode::BadClientId => "the broker refused the client id",
                ConnectReturnCode::RefusedProtocolVersion => "the broker does not speak MQTT 3.1.1",
                ConnectReturnCode::ServiceUnavailable => {
                    return ("the broker is unavailable".into(), true);
                }
                ConnectReturnCode::Success => return ("connected".into(), true),
            };
            (why.into(), false)
        }
        other => {
            let s = other.to_string();
            let lower = s.to_lowercase();
            if lower.contains("certificate") || lower.contains("unknownissuer") {
                (
                    format!("the broker's certificate is not trusted ({s}): check uplink.ca_file"),
                    false,
                )
            } else if lower.contains("tls") || lower.contains("handshake") {
                (format!("TLS failed: {s}"), false)
            } else {
                (format!("broker unreachable: {s}"), true)
            }
        }
    }
}
