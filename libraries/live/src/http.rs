//! The plain-HTTP side of the port: the web page and a channel list.

use crate::{lock, Shared, FARM_HTML, PAGE_HTML};
use std::io::Write;
use std::net::TcpStream;
use std::time::{Duration, Instant};

/// The request line and what matters of the headers.
#[derive(Debug)]
pub(crate) struct Head {
    pub method: String,
    pub path: String,
    /// `Upgrade: websocket` was asked for.
    pub websocket: bool,
    /// The request carries [`COMMAND_HEADER`].
    pub command: bool,
}

/// The header a `POST /command` must carry. A page of another origin
/// cannot send it without a CORS preflight, which this server never grants,
/// so a web page open in the operator's browser cannot command a vehicle.
pub const COMMAND_HEADER: &str = "X-Netinspect-Command";

/// Reads the request head without consuming it (the WebSocket handshake
/// reads it again). None when the peer sends no complete head within 2 s.
pub(crate) fn peek_head(stream: &TcpStream) -> Option<Head> {
    let mut buf = vec![0u8; 8192];
    let start = Instant::now();
    loop {
        let n = stream.peek(&mut buf).ok()?;
        if n == 0 {
            return None;
        }
        if let Some(end) = find(&buf[..n], b"\r\n\r\n") {
            return parse_head(&buf[..end]);
        }
        if n == buf.len() || start.elapsed() > Duration::from_secs(2) {
            return None;
        }
        std::thread::sleep(Duration::from_millis(5));
    }
}

fn find(hay: &[u8], needle: &[u8]) -> Option<usize> {
    hay.windows(needle.len()).position(|w| w == needle)
}

pub(crate) fn parse_head(bytes: &[u8]) -> Option<Head> {
    let text = std::str::from_utf8(bytes).ok()?;
    let mut lines = text.split("\r\n");
    let mut first = lines.next()?.split_whitespace();
    let method = first.next()?.to_string();
    let path = first.next()?.to_string();
    let (mut websocket, mut command) = (false, false);
    for l in lines {
        if let Some((k, v)) = l.split_once(':') {
            let k = k.trim();
            websocket |=
                k.eq_ignore_ascii_case("upgrade") && v.trim().eq_ignore_ascii_case("websocket");
            command |= k.eq_ignore_ascii_case(COMMAND_HEADER);
        }
    }
    Some(Head {
        method,
        path,
        websocket,
        command,
    })
}

fn write_response(mut stream: TcpStream, status: &str, ctype: &str, body: &[u8]) {
    let head = format!(
        "HTTP/1.1 {status}\r\nContent-Type: {ctype}\r\nContent-Length: {}\r\nCache-Control: no-store\r\nConnection: close\r\n\r\n",
        body.len()
    );
    let _ = stream.write_all(head.as_bytes());
    let _ = stream.write_all(body);
    let _ = stream.flush();
}

/// Answers 503 (or another status) with a line of text.
pub(crate) fn refuse(stream: TcpStream, status: &str, why: &str) {
    write_response(stream, status, "text/plain; charset=utf-8", why.as_bytes());
}

/// `POST /command?QUERY`: hands the query to the topside and answers its
/// reply (JSON), 503 when commands queue up, 504 when no reply comes in 20 s.
fn command(s: TcpStream, query: &str, shared: &Shared) {
    let (tx, rx) = crossbeam_channel::bounded(1);
    let req = crate::CommandRequest {
        query: query.to_string(),
        reply: tx,
    };
    if shared.commands.0.try_send(req).is_err() {
        return refuse(s, "503 Service Unavailable", "too many commands waiting");
    }
    match rx.recv_timeout(Duration::from_secs(20)) {
        Ok(body) => write_response(s, "200 OK", "application/json", body.as_bytes()),
        Err(_) => refuse(
            s,
            "504 Gateway Timeout",
            "no answer from the vehicle in 20 s",
        ),
    }
}

/// Answers a plain HTTP request: `/` the page, `/channels` the channels.
pub(crate) fn respond(stream: TcpStream, head: &Head, shared: &Shared) {
    // Consume the request so that closing does not reset the connection.
    let mut s = stream;
    let mut sink = [0u8; 8192];
    let _ = s.set_read_timeout(Some(Duration::from_millis(50)));
    let _ = std::io::Read::read(&mut s, &mut sink);
    let (path, query) = head
        .path
        .split_once('?')
        .unwrap_or((head.path.as_str(), ""));
    if head.method == "POST" && path == "/command" && shared.opts.farm {
        if !head.command {
            return refuse(
                s,
                "403 Forbidden",
                "a command needs the header X-Netinspect-Command: 1",
            );
        }
        return command(s, query, shared);
    }
    if head.method != "GET" {
        return refuse(
            s,
            "405 Method Not Allowed",
            "only GET (and POST /command on a topside)",
        );
    }
    match path {
        "/" | "/index.html" => write_response(
            s,
            "200 OK",
            "text/html; charset=utf-8",
            if shared.opts.farm {
                FARM_HTML
            } else {
                PAGE_HTML
            }
            .as_bytes(),
        ),
        "/farm" => write_response(
            s,
            "200 OK",
            "text/html; charset=utf-8",
            FARM_HTML.as_bytes(),
        ),
        "/channels" => {
            let chans: Vec<_> = lock(&shared.channels)
                .iter()
                .map(|c| serde_json::json!({"id": c.id, "topic": c.topic, "schemaName": c.schema_name}))
                .collect();
            let body =
                serde_json::json!({"channels": chans, "clients": lock(&shared.clients).len()});
            write_response(s, "200 OK", "application/json", body.to_string().as_bytes());
        }
        _ => refuse(
            s,
            "404 Not Found",
            "not found: the page is at /, the WebSocket at ws://HOST:PORT/",
        ),
    }
}
