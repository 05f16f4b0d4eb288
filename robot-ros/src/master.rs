//! The master's liveness: XML-RPC `getPid`, the call `rosnode` uses to
//! see that a master is up (roslibrust's master client is not public).

use tokio::io::{AsyncReadExt, AsyncWriteExt};

/// The master's pid, or why it did not answer.
pub async fn get_pid(master_uri: &str, caller: &str) -> Result<u32, String> {
    let authority = master_uri.trim_start_matches("http://").trim_end_matches('/');
    let body = format!(
        "<?xml version=\"1.0\"?><methodCall><methodName>getPid</methodName><params><param><value><string>/{}</string></value></param></params></methodCall>",
        caller.trim_start_matches('/')
    );
    let request = format!("POST / HTTP/1.0\r\nHost: {authority}\r\nContent-Type: text/xml\r\nContent-Length: {}\r\n\r\n{body}", body.len());
    let mut stream = tokio::net::TcpStream::connect(authority).await.map_err(|e| e.to_string())?;
    stream.write_all(request.as_bytes()).await.map_err(|e| e.to_string())?;
    let mut response = Vec::new();
    stream.take(64 * 1024).read_to_end(&mut response).await.map_err(|e| e.to_string())?;
    let text = String::from_utf8_lossy(&response);
    if !text.starts_with("HTTP/1.") || !text.contains(" 200 ") {
        return Err(format!("unexpected answer: {}", text.lines().next().unwrap_or("")));
    }
    // ... <value><int>1234</int></value> (the third value of [code, status, pid]).
    text.split("<int>")
        .nth(2)
        .or_else(|| text.split("<i4>").nth(2))
        .and_then(|s| s.split('<').next())
        .and_then(|s| s.trim().parse().ok())
        .ok_or_else(|| "no pid in the answer".to_owned())
}

/// Whether the master lists a publisher of `topic` (XML-RPC
/// `getPublishedTopics`, as `rostopic list` asks).
pub async fn publishes(master_uri: &str, caller: &str, topic: &str) -> Result<bool, String> {
    let answer = call(master_uri, "getPublishedTopics", &[caller, ""]).await?;
    Ok(answer.contains(&format!(">{topic}<")))
}

async fn call(master_uri: &str, method: &str, args: &[&str]) -> Result<String, String> {
    let authority = master_uri.trim_start_matches("http://").trim_end_matches('/');
    let params: String = args.iter().map(|a| format!("<param><value><string>{a}</string></value></param>")).collect();
    let body = format!("<?xml version=\"1.0\"?><methodCall><methodName>{method}</methodName><params>{params}</params></methodCall>");
    let request = format!("POST / HTTP/1.0\r\nHost: {authority}\r\nContent-Type: text/xml\r\nContent-Length: {}\r\n\r\n{body}", body.len());
    let mut stream = tokio::net::TcpStream::connect(authority).await.map_err(|e| e.to_string())?;
    stream.write_all(request.as_bytes()).await.map_err(|e| e.to_string())?;
    let mut response = Vec::new();
    stream.take(4 * 1024 * 1024).read_to_end(&mut response).await.map_err(|e| e.to_string())?;
    Ok(String::from_utf8_lossy(&response).into_owned())
}
