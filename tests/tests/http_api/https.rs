//! `--http-tls`: the API over HTTPS with the operator's certificate, a real
//! TLS client (rustls) trusting only that certificate; plain HTTP on the
//! same port gets no answer.

use std::sync::Arc;

use protocol::Role;
use tokio::io::{AsyncReadExt, AsyncWriteExt};

use crate::support::*;

async fn read_all(mut stream: impl tokio::io::AsyncRead + Unpin) -> String {
    let mut text = Vec::new();
    let _ = within(10, "response", stream.read_to_end(&mut text)).await;
    String::from_utf8_lossy(&text).into_owned()
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn the_api_answers_over_https_with_the_given_certificate() {
    let dir = tempfile::tempdir().unwrap();
    let certified = rcgen::generate_simple_self_signed(vec!["localhost".into()]).unwrap();
    let (cert, key) = (dir.path().join("api.crt"), dir.path().join("api.key"));
    std::fs::write(&cert, certified.cert.pem()).unwrap();
    std::fs::write(&key, certified.signing_key.serialize_pem()).unwrap();
    let mut config = test_config(&dir.path().join("data"));
    config.http = Some("127.0.0.1:0".into());
    config.http_tls = Some(coordinator::config::HttpTls { certificate: cert, private_key: key });
    let coordinator = within(20, "coordinator", coordinator::start(config)).await.unwrap();
    assert!(coordinator.https);
    let addr = coordinator.http_addr.unwrap();
    let token = issue_token(&coordinator, "https-viewer", Role::Viewer).await;
    let request = format!("GET /api/whoami HTTP/1.1\r\nHost: localhost\r\nAuthorization: Bearer {token}\r\nConnection: close\r\n\r\n");

    let mut roots = tokio_rustls::rustls::RootCertStore::empty();
    roots.add(certified.cert.der().clone()).unwrap();
    // ring, as the coordinator and Zenoh use (rustls deprecates it only to
    // point at aws-lc-rs's post-quantum key exchange).
    #[allow(deprecated)]
    let provider = Arc::new(tokio_rustls::rustls::crypto::ring::default_provider());
    let tls = tokio_rustls::rustls::ClientConfig::builder_with_provider(provider)
        .with_safe_default_protocol_versions()
        .unwrap()
        .with_root_certificates(roots)
        .with_no_client_auth();
    let tcp = tokio::net::TcpStream::connect(addr).await.unwrap();
    let name = tokio_rustls::rustls::pki_types::ServerName::try_from("localhost").unwrap();
    let mut stream = within(10, "TLS handshake", tokio_rustls::TlsConnector::from(Arc::new(tls)).connect(name, tcp)).await.expect("handshake");
    stream.write_all(request.as_bytes()).await.unwrap();
    let answer = read_all(stream).await;
    assert!(answer.starts_with("HTTP/1.1 200"), "{answer}");
    assert!(answer.contains("\"https-viewer\"") && answer.contains("\"viewer\""), "{answer}");

    // Plain HTTP to the HTTPS port: no HTTP answer, the token not accepted.
    let mut plain = tokio::net::TcpStream::connect(addr).await.unwrap();
    plain.write_all(request.as_bytes()).await.unwrap();
    let answer = read_all(plain).await;
    assert!(!answer.starts_with("HTTP/1.1 200"), "{answer}");

    within(10, "shutdown", coordinator.shutdown()).await.unwrap();
}
