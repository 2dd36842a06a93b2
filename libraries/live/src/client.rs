//! One client connection: the HTTP page or a Foxglove WebSocket session.

use crate::{http, lock, ClientSlot, Out, Shared, SUBPROTOCOL};
use std::net::{SocketAddr, TcpStream};
use std::sync::atomic::Ordering;
use std::sync::Arc;
use std::time::Duration;
use tungstenite::handshake::server::{Request, Response};
use tungstenite::http::HeaderValue;
use tungstenite::{Message, WebSocket};

/// How long a read waits before the queues are served again.
const POLL: Duration = Duration::from_millis(10);
/// A client that takes longer than this to take one message is dropped.
const WRITE_TIMEOUT: Duration = Duration::from_secs(5);
/// Data messages written between two polls of the socket.
const BURST: usize = 64;

/// Serves one accepted connection until it closes or the server stops.
pub(crate) fn serve(stream: TcpStream, peer: SocketAddr, shared: &Arc<Shared>) {
    // The listener is non-blocking; its streams must not be.
    if stream.set_nonblocking(false).is_err()
        || stream
            .set_read_timeout(Some(Duration::from_secs(2)))
            .is_err()
        || stream.set_write_timeout(Some(WRITE_TIMEOUT)).is_err()
    {
        return;
    }
    let Some(head) = http::peek_head(&stream) else {
        return;
    };
    if !head.websocket {
        http::respond(stream, &head, shared);
        return;
    }
    if lock(&shared.clients).len() >= shared.opts.max_clients {
        http::refuse(
            stream,
            "503 Service Unavailable",
            "too many live clients (live.max_clients)",
        );
        return;
    }
    let ws = tungstenite::accept_hdr(stream, |req: &Request, mut resp: Response| {
        let offered = req
            .headers()
            .get_all("Sec-WebSocket-Protocol")
            .iter()
            .filter_map(|v| v.to_str().ok())
            .flat_map(|v| v.split(','))
            .any(|p| p.trim() == SUBPROTOCOL);
        if offered {
            resp.headers_mut().insert(
                "Sec-WebSocket-Protocol",
                HeaderValue::from_static(SUBPROTOCOL),
            );
        }
        Ok(resp)
    });
    let mut ws = match ws {
        Ok(ws) => ws,
        Err(e) => {
            tracing::debug!("live view: handshake with {peer} failed: {e}");
            return;
        }
    };
    if ws.get_mut().set_read_timeout(Some(POLL)).is_err() {
        return;
    }
    let cap = shared.opts.client_queue.max(1);
    let (tx, rx) = crossbeam_channel::bounded(cap);
    let (ctrl_tx, ctrl_rx) = crossbeam_channel::bounded(256);
    let slot = Arc::new(ClientSlot {
        subs: Default::default(),
        tx,
        rx,
        ctrl_tx,
        ctrl_rx,
        alive: true.into(),
    });
    // The slot is visible before the channels are listed, so a channel made
    // in between is in the list or in the slot's protocol queue (perhaps in
    // both: a repeated advertise is harmless), never in neither. The queue
    // is written only after the greeting, so nothing comes before serverInfo.
    lock(&shared.clients).push(Arc::clone(&slot));
    let hello = [shared.server_info(), shared.advertise_all()];
    let mut ok = hello
        .into_iter()
        .all(|t| ws.write(Message::text(t)).is_ok())
        && ws.flush().is_ok();
    tracing::info!("live view: client {peer} connected");
    while ok && !shared.stop.load(Ordering::Relaxed) && slot.alive.load(Ordering::Relaxed) {
        ok = session_step(&mut ws, &slot, shared);
    }
    // Leave: the subscriptions no longer count.
    for ch in lock(&slot.subs).keys() {
        if let Some(c) = shared.channel(*ch) {
            c.subscribers.fetch_sub(1, Ordering::Relaxed);
        }
    }
    lock(&shared.clients).retain(|c| !Arc::ptr_eq(c, &slot));
    let _ = ws.close(None);
    let _ = ws.flush();
    tracing::info!("live view: client {peer} left");
}

/// One poll of the socket and one burst of queued messages; false to end.
fn session_step(ws: &mut WebSocket<TcpStream>, slot: &ClientSlot, shared: &Shared) -> bool {
    match ws.read() {
        Ok(Message::Text(t)) => on_request(t.as_str(), slot, shared, ws),
        Ok(Message::Close(_)) => return false,
        Ok(_) => {}
        Err(tungstenite::Error::Io(e))
            if matches!(
                e.kind(),
                std::io::ErrorKind::WouldBlock | std::io::ErrorKind::TimedOut
            ) => {}
        Err(_) => return false,
    }
    while let Ok(Out::Text(t)) = slot.ctrl_rx.try_recv() {
        if ws.write(Message::text(t)).is_err() {
            return false;
        }
    }
    for _ in 0..BURST {
        let Ok(m) = slot.rx.try_recv() else { break };
        let Out::Data {
            channel,
            log_ns,
            payload,
        } = m
        else {
            continue;
        };
        let Some(sub) = lock(&slot.subs).get(&channel).copied() else {
            continue; // unsubscribed since it was queued
        };
        if ws
            .write(Message::binary(data_frame(sub, log_ns, &payload)))
            .is_err()
        {
            return false;
        }
        shared.sent.fetch_add(1, Ordering::Relaxed);
    }
    ws.flush().is_ok()
}

/// A Message Data frame: opcode 0x01, subscription id, log time, payload.
pub(crate) fn data_frame(sub: u32, log_ns: u64, payload: &[u8]) -> Vec<u8> {
    let mut b = Vec::with_capacity(13 + payload.len());
    b.push(0x01);
    b.extend_from_slice(&sub.to_le_bytes());
    b.extend_from_slice(&log_ns.to_le_bytes());
    b.extend_from_slice(payload);
    b
}

/// A status message of the protocol (level 0 info, 1 warning, 2 error).
fn status(level: u8, message: &str) -> String {
    serde_json::json!({"op": "status", "level": level, "message": message}).to_string()
}

fn on_request(text: &str, slot: &ClientSlot, shared: &Shared, ws: &mut WebSocket<TcpStream>) {
    let Ok(v) = serde_json::from_str::<serde_json::Value>(text) else {
        let _ = ws.write(Message::text(status(2, "request is not JSON")));
        return;
    };
    match v["op"].as_str() {
        Some("subscribe") => {
            for s in v["subscriptions"].as_array().into_iter().flatten() {
                let (Some(id), Some(ch)) = (s["id"].as_u64(), s["channelId"].as_u64()) else {
                    let _ = ws.write(Message::text(status(
                        2,
                        "subscribe: id and channelId must be numbers",
                    )));
                    continue;
                };
                let (id, ch) = (id as u32, ch as u32);
                let Some(c) = shared.channel(ch) else {
                    let _ = ws.write(Message::text(status(
                        1,
                        &format!("subscribe: no channel {ch}"),
                    )));
                    continue;
                };
                let mut subs = lock(&slot.subs);
                if subs.values().any(|x| *x == id) {
                    let _ = ws.write(Message::text(status(
                        2,
                        &format!("subscribe: id {id} in use"),
                    )));
                    continue;
                }
                if subs.insert(ch, id).is_none() {
                    c.subscribers.fetch_add(1, Ordering::Relaxed);
                }
            }
        }
        Some("unsubscribe") => {
            for id in v["subscriptionIds"].as_array().into_iter().flatten() {
                let Some(id) = id.as_u64() else { continue };
                let mut subs = lock(&slot.subs);
                let chans: Vec<u32> = subs
                    .iter()
                    .filter(|(_, s)| u64::from(**s) == id)
                    .map(|(c, _)| *c)
                    .collect();
                for ch in chans {
                    subs.remove(&ch);
                    if let Some(c) = shared.channel(ch) {
                        c.subscribers.fetch_sub(1, Ordering::Relaxed);
                    }
                }
            }
        }
        Some(op) => {
            let _ = ws.write(Message::text(status(
                1,
                &format!("operation `{op}` is not supported"),
            )));
        }
        None => {
            let _ = ws.write(Message::text(status(2, "request without `op`")));
        }
    }
}
