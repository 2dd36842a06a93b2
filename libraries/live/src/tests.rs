use super::*;
use crate::probe::Probe;
use std::io::{Read, Write};
use std::time::Instant;

fn server(queue: usize) -> Server {
    Server::start(Options {
        bind: "127.0.0.1:0".into(),
        max_clients: 2,
        client_queue: queue,
        name: "test".into(),
        farm: false,
    })
    .unwrap()
}

fn schema() -> serde_json::Value {
    serde_json::json!({"type": "object", "properties": {"x": {"type": "number"}}})
}

fn wait(cond: impl Fn() -> bool) {
    let t = Instant::now();
    while !cond() && t.elapsed() < Duration::from_secs(5) {
        std::thread::sleep(Duration::from_millis(5));
    }
    assert!(cond(), "condition not met within 5 s");
}

#[test]
fn a_client_sees_channels_advertised_and_gets_what_it_subscribed() {
    let s = server(16);
    let a = s.channel("/a", "test.A", &schema());
    let b = s.channel("/b", "test.B", &schema());
    assert_eq!(
        s.channel("/a", "test.A", &schema()),
        a,
        "one channel per topic"
    );
    let mut p = Probe::connect(&s.local_addr().to_string()).unwrap();
    p.run_for(Duration::from_secs(2), |_| {}, |p| p.channels.len() == 2)
        .unwrap();
    assert_eq!(p.server_info["op"], "serverInfo");
    let ca = &p.channels["/a"];
    assert_eq!(
        (ca.id, ca.encoding.as_str(), ca.schema_name.as_str()),
        (a, "json", "test.A")
    );
    assert_eq!(
        serde_json::from_str::<serde_json::Value>(&ca.schema).unwrap(),
        schema()
    );
    // A channel that appears later is advertised to the connected client.
    let c = s.channel("/c", "test.C", &schema());
    p.run_for(
        Duration::from_secs(2),
        |_| {},
        |p| p.channels.contains_key("/c"),
    )
    .unwrap();
    assert_eq!(p.channels["/c"].id, c);

    assert!(!s.subscribed(a));
    p.subscribe(&["/a", "/c"]).unwrap();
    wait(|| s.subscribed(a) && s.subscribed(c));
    assert!(!s.subscribed(b));
    s.publish(a, 7, br#"{"x":1}"#);
    s.publish(b, 8, br#"{"x":2}"#);
    s.publish(c, 9, br#"{"x":3}"#);
    let mut got = Vec::new();
    p.run_for(Duration::from_secs(2), |r| got.push(r.clone()), |_| false)
        .ok();
    let topics: Vec<_> = got.iter().map(|r| (r.topic.as_str(), r.log_ns)).collect();
    assert_eq!(
        topics,
        vec![("/a", 7), ("/c", 9)],
        "only subscribed channels, in order"
    );
    assert_eq!(got[0].payload, br#"{"x":1}"#);
    // Unsubscribed: nothing more, and the server stops copying.
    p.unsubscribe_all().unwrap();
    wait(|| !s.subscribed(a) && !s.subscribed(c));
    s.publish(a, 10, b"{}");
    let mut more = 0;
    p.run_for(Duration::from_millis(300), |_| more += 1, |_| false)
        .unwrap();
    assert_eq!(more, 0);
    drop(p);
    wait(|| s.stats().clients == 0);
}

#[test]
fn a_slow_client_loses_its_oldest_messages_and_publish_never_waits() {
    let s = server(8);
    let a = s.channel("/a", "test.A", &schema());
    let mut p = Probe::connect(&s.local_addr().to_string()).unwrap();
    p.run_for(
        Duration::from_secs(2),
        |_| {},
        |p| p.channels.contains_key("/a"),
    )
    .unwrap();
    p.subscribe(&["/a"]).unwrap();
    wait(|| s.subscribed(a));
    // The client does not read: 20 000 messages of 64 KB (1.3 GB) cannot
    // all be buffered by the sockets. A publish that waited on the socket
    // would hang here; each returns, and the queue dropped the oldest.
    let big = vec![b'x'; 64 * 1024];
    for i in 0..20_000u64 {
        s.publish(a, i, &big);
    }
    let st = s.stats();
    assert!(st.dropped > 10_000, "{st:?}");
    // The newest message is the last one the client gets.
    let last = std::cell::Cell::new(None);
    p.run_for(
        Duration::from_secs(10),
        |r| last.set(Some(r.log_ns)),
        |_| last.get() == Some(19_999),
    )
    .unwrap();
    assert_eq!(last.get(), Some(19_999));
}

#[test]
fn the_page_and_the_channel_list_are_served_over_plain_http() {
    let s = server(4);
    s.channel("/sonar/frame", "foxglove.RawImage", &schema());
    let get = |path: &str| {
        let mut c = std::net::TcpStream::connect(s.local_addr()).unwrap();
        write!(c, "GET {path} HTTP/1.1\r\nHost: x\r\n\r\n").unwrap();
        let mut out = String::new();
        c.read_to_string(&mut out).unwrap();
        out
    };
    let page = get("/");
    assert!(page.starts_with("HTTP/1.1 200 OK"), "{}", &page[..40]);
    assert!(page.contains("foxglove.websocket.v1") && page.contains("<canvas id=\"sonar\""));
    let ch = get("/channels");
    assert!(ch.contains("\"topic\":\"/sonar/frame\""), "{ch}");
    assert!(get("/nothing").starts_with("HTTP/1.1 404"));
}

#[test]
fn more_clients_than_allowed_are_refused_and_bad_requests_get_a_status() {
    let s = server(4);
    let addr = s.local_addr().to_string();
    let _p1 = Probe::connect(&addr).unwrap();
    let mut p2 = Probe::connect(&addr).unwrap();
    wait(|| s.stats().clients == 2);
    assert!(
        Probe::connect(&addr).is_err(),
        "third client refused (max_clients 2)"
    );
    p2.subscribe(&[]).unwrap();
    // A subscription to a channel that does not exist: a warning status.
    let bad = serde_json::json!({"op": "subscribe", "subscriptions": [{"id": 1, "channelId": 99}]});
    p2_send(&mut p2, &bad.to_string());
    p2.run_for(Duration::from_secs(2), |_| {}, |p| !p.statuses.is_empty())
        .unwrap();
    assert_eq!(p2.statuses[0]["level"], 1, "{:?}", p2.statuses);
}

fn p2_send(p: &mut Probe, text: &str) {
    p.send_text(text).unwrap();
}

#[test]
fn a_bad_bind_address_names_the_key() {
    let e = Server::start(Options {
        bind: "not an address".into(),
        max_clients: 1,
        client_queue: 1,
        name: "t".into(),
        farm: false,
    })
    .unwrap_err();
    assert!(e.to_string().contains("live.bind"), "{e}");
}

#[test]
fn the_data_frame_is_opcode_subscription_time_payload() {
    let f = client::data_frame(0x0102_0304, 0x0a0b_0c0d_0e0f_1011, b"{}");
    assert_eq!(f[0], 1);
    assert_eq!(&f[1..5], &[4, 3, 2, 1]);
    assert_eq!(&f[5..13], &[0x11, 0x10, 0x0f, 0x0e, 0x0d, 0x0c, 0x0b, 0x0a]);
    assert_eq!(&f[13..], b"{}");
    let h = http::parse_head(b"GET / HTTP/1.1\r\nHost: a\r\nUpgrade: WebSocket").unwrap();
    assert!(h.websocket && h.path == "/");
}
