//! The live Foxglove WebSocket server (`loop --live`) seen from a WebSocket client speaking the
//! Foxglove protocol, and the recorder's closed-loop topics (`/camera`, `/perception`) read back
//! with the `mcap` crate's reader.

use culturesim::scene::ArmCommand;
use std::collections::BTreeMap;
use std::net::TcpStream;
use std::time::{Duration, Instant};

use base64::Engine as _;
use serde_json::{Value, json};
use tungstenite::client::IntoClientRequest;
use tungstenite::stream::MaybeTlsStream;
use tungstenite::{Message, WebSocket};

use culturesim::camera::{Frame, Perceived};
use culturesim::drivers::arm::ArmState;
use culturesim::io::live::LiveServer;
use culturesim::io::record::{Recorder, Sink, TOPICS, Topic};

type Client = WebSocket<MaybeTlsStream<TcpStream>>;

fn names() -> Vec<String> {
    ["12", "13", "21"].iter().map(|s| s.to_string()).collect()
}

fn arm() -> ArmState {
    ArmState {
        joints_deg: [-10.0, 5.0, 0.0, 0.0, 0.0, 2.5],
        at_limit: true,
    }
}

fn frame(t_s: f64) -> Frame {
    let mut image = image::RgbImage::new(8, 6);
    image.put_pixel(1, 2, image::Rgb([255, 0, 0]));
    image.put_pixel(7, 5, image::Rgb([0, 90, 200]));
    Frame { t_s, image }
}

fn perceived() -> Perceived {
    Perceived {
        left_fraction: 0.25,
        right_fraction: 0.0,
        left: true,
        right: false,
    }
}

/// Connect with the Foxglove subprotocol; reads time out after 100 ms.
fn connect(server: &LiveServer) -> Client {
    connect_offering(server, "foxglove.sdk.v1", "foxglove.sdk.v1")
}

/// Connect offering the subprotocols `offer` (a header value), expecting `chosen` back.
fn connect_offering(server: &LiveServer, offer: &str, chosen: &str) -> Client {
    let mut req = server.url().into_client_request().unwrap();
    req.headers_mut()
        .insert("Sec-WebSocket-Protocol", offer.parse().unwrap());
    let (mut ws, resp) = tungstenite::connect(req).expect("connect to the live server");
    assert_eq!(resp.headers()["sec-websocket-protocol"], chosen, "{offer}");
    if let MaybeTlsStream::Plain(s) = ws.get_mut() {
        s.set_read_timeout(Some(Duration::from_millis(100)))
            .unwrap();
    }
    ws
}

/// The next message, or None when none came within the read timeout.
fn read(ws: &mut Client) -> Option<Message> {
    match ws.read() {
        Ok(m) => Some(m),
        Err(tungstenite::Error::Io(e))
            if matches!(
                e.kind(),
                std::io::ErrorKind::WouldBlock | std::io::ErrorKind::TimedOut
            ) =>
        {
            None
        }
        Err(e) => panic!("websocket read: {e}"),
    }
}

/// Read until the advertisement of all our topics: topic → channel JSON.
fn advertised(ws: &mut Client) -> BTreeMap<String, Value> {
    let mut channels = BTreeMap::new();
    let deadline = Instant::now() + Duration::from_secs(10);
    while channels.len() < TOPICS.len() {
        assert!(Instant::now() < deadline, "advertised only {channels:?}");
        if let Some(Message::Text(t)) = read(ws) {
            let v: Value = serde_json::from_str(t.as_str()).unwrap();
            if v["op"] == "advertise" {
                for c in v["channels"].as_array().unwrap() {
                    channels.insert(c["topic"].as_str().unwrap().to_string(), c.clone());
                }
            }
        }
    }
    channels
}

/// Subscribe to `topics` (subscription id = position + 1) and wait until the server has them.
fn subscribe(
    ws: &mut Client,
    server: &LiveServer,
    ads: &BTreeMap<String, Value>,
    topics: &[Topic],
) {
    let subs: Vec<Value> = topics
        .iter()
        .enumerate()
        .map(|(k, t)| json!({"id": k + 1, "channelId": ads[t.name()]["id"]}))
        .collect();
    let msg = json!({"op": "subscribe", "subscriptions": subs}).to_string();
    ws.send(Message::text(msg)).unwrap();
    let deadline = Instant::now() + Duration::from_secs(10);
    while !topics.iter().all(|&t| server.is_subscribed(t)) {
        assert!(Instant::now() < deadline, "subscriptions not taken");
        // Keep reading so the server's control messages are consumed.
        let _ = read(ws);
    }
}

/// A binary MessageData frame: (subscription id, log time ns, payload).
fn message_data(data: &[u8]) -> (u32, u64, Vec<u8>) {
    assert!(data.len() >= 13, "short binary frame");
    assert_eq!(data[0], 1, "opcode of MessageData");
    let sub = u32::from_le_bytes(data[1..5].try_into().unwrap());
    let t = u64::from_le_bytes(data[5..13].try_into().unwrap());
    (sub, t, data[13..].to_vec())
}

/// Binary frames received until `n` came and then `quiet` passed without another.
fn receive(ws: &mut Client, n: usize, quiet: Duration) -> Vec<(u32, u64, Vec<u8>)> {
    let mut got = Vec::new();
    let deadline = Instant::now() + Duration::from_secs(10);
    let mut last = Instant::now();
    loop {
        match read(ws) {
            Some(Message::Binary(b)) => {
                got.push(message_data(&b));
                last = Instant::now();
            }
            Some(_) => {}
            None => {}
        }
        if got.len() >= n && last.elapsed() >= quiet {
            return got;
        }
        assert!(
            Instant::now() < deadline,
            "received {} of {n} messages",
            got.len()
        );
    }
}

fn decode_png(msg: &Value) -> image::RgbImage {
    assert_eq!(msg["format"], "png");
    let png = base64::engine::general_purpose::STANDARD
        .decode(msg["data"].as_str().unwrap())
        .unwrap();
    image::load_from_memory_with_format(&png, image::ImageFormat::Png)
        .unwrap()
        .to_rgb8()
}

#[test]
fn live_server_advertises_every_topic_and_sends_only_subscribed_messages() {
    let mut server = LiveServer::start("127.0.0.1:0", &names()).expect("start");
    assert_ne!(server.local_addr().port(), 0);
    let mut ws = connect(&server);
    let ads = advertised(&mut ws);
    for topic in Topic::ALL {
        let c = &ads[topic.name()];
        assert_eq!(c["encoding"], "json", "{c}");
        assert_eq!(c["schemaName"], topic.schema_name());
        assert_eq!(c["schemaEncoding"], "jsonschema");
        let schema: Value = serde_json::from_str(c["schema"].as_str().unwrap()).unwrap();
        assert_eq!(
            schema,
            serde_json::from_slice::<Value>(&topic.schema()).unwrap()
        );
    }
    assert_eq!(ads.len(), TOPICS.len());
    assert_eq!(ads["/camera"]["schemaName"], "foxglove.CompressedImage");

    let subscribed = [Topic::DishState, Topic::Command, Topic::Camera];
    subscribe(&mut ws, &server, &ads, &subscribed);
    assert!(!server.is_subscribed(Topic::Spikes));
    assert_eq!(server.client_count(), 1);

    server.dish_state(0.001, &[1.5, -2.0, 0.25]).unwrap();
    server.spike(0.001, 1).unwrap();
    server
        .decision(0.002, &[0.5, -0.5], Some(ArmCommand::Left), &arm())
        .unwrap();
    server.decision(0.003, &[0.0, 0.0], None, &arm()).unwrap();
    server.stimulation(0.003, &[0, 2]).unwrap();
    server.camera_frame(&frame(0.004)).unwrap();
    server.perception(0.004, &perceived()).unwrap();
    server.dish_state(0.005, &[0.0, 1.0, 2.0]).unwrap();

    let got = receive(&mut ws, 4, Duration::from_millis(300));
    let by_sub = |id: u32| -> Vec<(u64, Value)> {
        got.iter()
            .filter(|g| g.0 == id)
            .map(|g| (g.1, serde_json::from_slice(&g.2).expect("JSON payload")))
            .collect()
    };
    assert!(
        got.iter().all(|g| (1..=3).contains(&g.0)),
        "unsubscribed data"
    );
    assert_eq!(got.len(), 4);
    assert_eq!(
        by_sub(1),
        [
            (1_000_000, json!({"t_s": 0.001, "volts": [1.5, -2.0, 0.25]})),
            (5_000_000, json!({"t_s": 0.005, "volts": [0.0, 1.0, 2.0]})),
        ]
    );
    assert_eq!(
        by_sub(2),
        [(2_000_000, json!({"t_s": 0.002, "command": "left"}))]
    );
    let cam = by_sub(3);
    assert_eq!(cam.len(), 1);
    assert_eq!(cam[0].0, 4_000_000);
    assert_eq!(cam[0].1["timestamp"], json!({"sec": 0, "nsec": 4_000_000}));
    assert_eq!(cam[0].1["frame_id"], "camera");
    assert_eq!(decode_png(&cam[0].1), frame(0.004).image);
    server.stop();
}

/// The first message of a connection: the server's `serverInfo`.
fn server_info(ws: &mut Client) -> Value {
    let deadline = Instant::now() + Duration::from_secs(10);
    loop {
        assert!(Instant::now() < deadline, "no serverInfo");
        match read(ws) {
            Some(Message::Text(t)) => return serde_json::from_str(t.as_str()).unwrap(),
            Some(m) => panic!("first message is not serverInfo: {m:?}"),
            None => {}
        }
    }
}

/// Publish a dish state and a spike; a client subscribed to both receives exactly them.
fn publish_and_receive(server: &mut LiveServer, ws: &mut Client) {
    server.dish_state(0.001, &[1.5, -2.0, 0.25]).unwrap();
    server.spike(0.002, 1).unwrap();
    server.decision(0.003, &[0.0, 0.0], None, &arm()).unwrap();
    let got = receive(ws, 2, Duration::from_millis(300));
    let got: Vec<(u32, u64, Value)> = got
        .into_iter()
        .map(|(sub, t, data)| (sub, t, serde_json::from_slice(&data).unwrap()))
        .collect();
    assert_eq!(
        got,
        [
            (
                1,
                1_000_000,
                json!({"t_s": 0.001, "volts": [1.5, -2.0, 0.25]})
            ),
            (
                2,
                2_000_000,
                json!({"t_s": 0.002, "channel": 1, "electrode": "13"})
            ),
        ]
    );
}

/// A client of the Foxglove ws-protocol (`@foxglove/ws-protocol`, Lichtblick, older Foxglove
/// apps) offers only `foxglove.websocket.v1`: it gets that name back, the serverInfo, every
/// channel with its schema inline, and the messages it subscribed to.
#[test]
fn a_client_offering_only_foxglove_websocket_v1_is_served() {
    let mut server = LiveServer::start("127.0.0.1:0", &names()).unwrap();
    let mut ws = connect_offering(&server, "foxglove.websocket.v1", "foxglove.websocket.v1");
    let info = server_info(&mut ws);
    assert_eq!(info["op"], "serverInfo", "{info}");
    assert_eq!(info["name"], "culturesim");
    let ads = advertised(&mut ws);
    assert_eq!(ads.len(), TOPICS.len());
    for topic in Topic::ALL {
        let c = &ads[topic.name()];
        assert_eq!(c["schemaName"], topic.schema_name(), "{c}");
        assert_eq!(
            c["schema"].as_str().unwrap().as_bytes(),
            &topic.schema()[..]
        );
    }
    subscribe(&mut ws, &server, &ads, &[Topic::DishState, Topic::Spikes]);
    assert_eq!(server.client_count(), 1);
    publish_and_receive(&mut server, &mut ws);
    // Its unsubscribe reaches the server too.
    let msg = json!({"op": "unsubscribe", "subscriptionIds": [1, 2]}).to_string();
    ws.send(Message::text(msg)).unwrap();
    let deadline = Instant::now() + Duration::from_secs(10);
    while server.is_subscribed(Topic::DishState) || server.is_subscribed(Topic::Spikes) {
        assert!(Instant::now() < deadline, "unsubscribe not taken");
        let _ = read(&mut ws);
    }
    ws.close(None).unwrap();
    server.stop();
}

/// Clients offering the crate's own names negotiate as the crate decides, through the listener
/// in front of it: `foxglove.sdk.v1` (inline schemas, as the ws-protocol) and `foxglove.sdk.v1.1`
/// (preferred when offered, whatever else is).
#[test]
fn clients_offering_the_sdk_subprotocols_are_served_as_by_the_crate() {
    let mut server = LiveServer::start("127.0.0.1:0", &names()).unwrap();
    let mut ws = connect_offering(
        &server,
        "foxglove.websocket.v1, foxglove.sdk.v1",
        "foxglove.sdk.v1",
    );
    assert_eq!(server_info(&mut ws)["op"], "serverInfo");
    let ads = advertised(&mut ws);
    subscribe(&mut ws, &server, &ads, &[Topic::DishState, Topic::Spikes]);
    publish_and_receive(&mut server, &mut ws);
    drop(ws);

    for offer in [
        "foxglove.sdk.v1.1",
        "foxglove.websocket.v1, foxglove.sdk.v1.1",
    ] {
        let mut ws = connect_offering(&server, offer, "foxglove.sdk.v1.1");
        assert_eq!(server_info(&mut ws)["op"], "serverInfo");
        // The schema-table advertisement: channels name their schema by id.
        let ads = advertised(&mut ws);
        assert_eq!(ads.len(), TOPICS.len());
    }
    server.stop();
}

/// What a plain TCP client gets back for `request`: the whole answer, until the server closes.
fn raw_answer(server: &LiveServer, request: &[u8]) -> String {
    use std::io::{Read, Write};
    let mut s = TcpStream::connect(server.local_addr()).unwrap();
    s.set_read_timeout(Some(Duration::from_secs(15))).unwrap();
    s.write_all(request).unwrap();
    let mut out = Vec::new();
    s.read_to_end(&mut out)
        .expect("the server answers and closes");
    String::from_utf8_lossy(&out).into_owned()
}

/// A client that offers no Foxglove subprotocol (or no valid upgrade request at all) gets an
/// HTTP 400 saying why, and the server goes on serving the next client.
#[test]
fn a_client_offering_no_foxglove_subprotocol_is_refused_with_a_reason() {
    let server = LiveServer::start("127.0.0.1:0", &names()).unwrap();
    let accepted = "foxglove.sdk.v1.1, foxglove.sdk.v1, foxglove.websocket.v1";

    let mut req = server.url().into_client_request().unwrap();
    req.headers_mut().insert(
        "Sec-WebSocket-Protocol",
        "foxglove.websocket.v2".parse().unwrap(),
    );
    match tungstenite::connect(req) {
        Err(tungstenite::Error::Http(resp)) => assert_eq!(resp.status(), 400),
        other => panic!("not refused: {other:?}"),
    }

    let upgrade = |protocol: &str| {
        format!(
            "GET / HTTP/1.1\r\nHost: {}\r\nUpgrade: websocket\r\nConnection: Upgrade\r\n\
             Sec-WebSocket-Key: dGhlIHNhbXBsZSBub25jZQ==\r\nSec-WebSocket-Version: 13\r\n\
             {protocol}\r\n",
            server.local_addr()
        )
    };
    let answer = raw_answer(
        &server,
        upgrade("Sec-WebSocket-Protocol: json, foxglove\r\n").as_bytes(),
    );
    assert!(
        answer.starts_with("HTTP/1.1 400 Bad Request\r\n"),
        "{answer}"
    );
    assert!(
        answer.contains("(Sec-WebSocket-Protocol: json, foxglove); offer one of")
            && answer.contains(accepted),
        "{answer}"
    );
    let answer = raw_answer(&server, upgrade("").as_bytes());
    assert!(answer.starts_with("HTTP/1.1 400"), "{answer}");
    assert!(
        answer.contains("(Sec-WebSocket-Protocol: none)"),
        "{answer}"
    );

    // Not HTTP, a head too long, a head cut short: refused, never a panic.
    let answer = raw_answer(&server, b"\x16\x03\x01 not http\r\n\r\n");
    assert!(
        answer.starts_with("HTTP/1.1 400") && answer.contains("malformed"),
        "{answer}"
    );
    let long = format!("GET / HTTP/1.1\r\nX-Long: {}\r\n\r\n", "a".repeat(20_000));
    let answer = raw_answer(&server, long.as_bytes());
    assert!(answer.contains("longer than 16384 bytes"), "{answer}");
    {
        use std::io::Write;
        let mut s = TcpStream::connect(server.local_addr()).unwrap();
        s.write_all(b"GET / HTTP/1.1\r\nHost: x\r\n").unwrap();
    }

    // A valid client still gets in.
    let mut ws = connect_offering(&server, "foxglove.websocket.v1", "foxglove.websocket.v1");
    assert_eq!(server_info(&mut ws)["op"], "serverInfo");
    assert_eq!(advertised(&mut ws).len(), TOPICS.len());
    server.stop();
}

#[test]
fn live_and_mcap_sinks_carry_the_same_schemas_and_message_bytes() {
    let dir = tempfile::tempdir().unwrap();
    let path = dir.path().join("both.mcap");
    let server = LiveServer::start("127.0.0.1:0", &names()).unwrap();
    let mut ws = connect(&server);
    let ads = advertised(&mut ws);
    let subscribed = [
        Topic::Spikes,
        Topic::Stimulation,
        Topic::Perception,
        Topic::ArmState,
    ];
    subscribe(&mut ws, &server, &ads, &subscribed);

    // What a command holding several sinks does.
    let mut sinks: Vec<Box<dyn Sink>> = vec![
        Box::new(Recorder::create(&path, &names()).unwrap()),
        Box::new(server),
    ];
    for s in sinks.iter_mut() {
        s.stimulation(0.0, &[]).unwrap();
        s.spike(0.0105, 2).unwrap();
        s.stimulation(0.011, &[]).unwrap(); // unchanged: not sent
        s.stimulation(0.012, &[1]).unwrap();
        s.decision(0.02, &[0.1, 0.2], Some(ArmCommand::Right), &arm())
            .unwrap();
        s.perception(0.03, &perceived()).unwrap();
    }
    let live = receive(&mut ws, 5, Duration::from_millis(300));
    for s in sinks {
        s.finish().unwrap();
    }

    let bytes = std::fs::read(&path).unwrap();
    let summary = mcap::Summary::read(&bytes).unwrap().expect("summary");
    for ch in summary.channels.values() {
        let schema = ch.schema.as_ref().unwrap();
        let ad = &ads[&ch.topic];
        assert_eq!(ad["schemaName"], schema.name.as_str());
        assert_eq!(ad["schema"].as_str().unwrap().as_bytes(), &schema.data[..]);
        assert_eq!(ad["encoding"], ch.message_encoding.as_str());
    }
    assert_eq!(summary.channels.len(), TOPICS.len());
    let mut file: Vec<(String, u64, Vec<u8>)> = Vec::new();
    for m in mcap::MessageStream::new(&bytes).unwrap() {
        let m = m.unwrap();
        let topic = Topic::from_name(&m.channel.topic).unwrap();
        if subscribed.contains(&topic) {
            file.push((m.channel.topic.clone(), m.log_time, m.data.to_vec()));
        }
    }
    let live: Vec<(String, u64, Vec<u8>)> = live
        .into_iter()
        .map(|(sub, t, data)| (subscribed[sub as usize - 1].name().to_string(), t, data))
        .collect();
    assert_eq!(file.len(), 5, "{file:?}");
    assert_eq!(live, file);
}

#[test]
fn a_slow_client_does_not_block_publishing() {
    let mut server = LiveServer::start("127.0.0.1:0", &names()).unwrap();
    let mut ws = connect(&server);
    let ads = advertised(&mut ws);
    subscribe(&mut ws, &server, &ads, &[Topic::DishState]);
    // The client reads nothing more: its socket and queue fill, the oldest messages go.
    let (tx, rx) = std::sync::mpsc::channel();
    let publisher = std::thread::spawn(move || {
        let volts = vec![-12.345_678_9; 120];
        let t0 = Instant::now();
        for k in 0..50_000 {
            server.dish_state(k as f64 * 1e-3, &volts).unwrap();
        }
        let _ = tx.send(t0.elapsed());
        server
    });
    let took = rx
        .recv_timeout(Duration::from_secs(60))
        .expect("publishing blocked on a client that does not read");
    assert!(took < Duration::from_secs(30), "publishing took {took:?}");
    let server = publisher.join().unwrap();
    drop(ws);
    server.stop();
}

#[test]
fn stopping_the_live_server_disconnects_clients_and_frees_the_port() {
    let server = LiveServer::start("127.0.0.1:0", &names()).unwrap();
    let addr = server.local_addr();
    let mut ws = connect(&server);
    advertised(&mut ws);
    server.stop();
    let deadline = Instant::now() + Duration::from_secs(5);
    loop {
        match ws.read() {
            Ok(Message::Close(_)) | Err(tungstenite::Error::ConnectionClosed) => break,
            Err(tungstenite::Error::Io(e))
                if matches!(
                    e.kind(),
                    std::io::ErrorKind::WouldBlock | std::io::ErrorKind::TimedOut
                ) => {}
            Err(_) => break, // reset, or closed without a handshake: disconnected all the same
            Ok(_) => {}
        }
        assert!(Instant::now() < deadline, "client still connected");
    }
    // The port comes free (the accept loop ends asynchronously).
    let deadline = Instant::now() + Duration::from_secs(5);
    while let Err(e) = std::net::TcpListener::bind(addr) {
        assert!(Instant::now() < deadline, "port still taken: {e}");
        std::thread::sleep(Duration::from_millis(50));
    }
}

#[test]
fn live_server_bad_addresses_are_errors_not_panics() {
    for bad in ["nonsense", "127.0.0.1:99999", "127.0.0.1:", ":8765", ""] {
        let e = LiveServer::start(bad, &names()).expect_err(bad);
        assert!(e.to_string().contains("live server on"), "{e}");
    }
    // A port already taken.
    let taken = std::net::TcpListener::bind("127.0.0.1:0").unwrap();
    let addr = taken.local_addr().unwrap().to_string();
    let e = LiveServer::start(&addr, &names()).expect_err("port taken");
    let msg = e.to_string();
    assert!(msg.contains(&addr) && msg.contains("bind"), "{msg}");
    // And by another live server.
    let first = LiveServer::start("127.0.0.1:0", &names()).unwrap();
    let again = first.local_addr().to_string();
    assert!(LiveServer::start(&again, &names()).is_err());
}

#[test]
fn mcap_recorder_writes_camera_and_perception_channels() {
    let dir = tempfile::tempdir().unwrap();
    let path = dir.path().join("loop.mcap");
    let mut rec = Recorder::create(&path, &names()).unwrap();
    for k in 0..3 {
        rec.camera_frame(&frame(0.1 * k as f64)).unwrap();
    }
    for t in [0.05, 0.15, 0.25, 0.35] {
        rec.perception(t, &perceived()).unwrap();
    }
    rec.finish().unwrap();

    let bytes = std::fs::read(&path).unwrap();
    let mut counts = BTreeMap::<String, u64>::new();
    for m in mcap::MessageStream::new(&bytes).unwrap() {
        let m = m.unwrap();
        let v: Value = serde_json::from_slice(&m.data).unwrap();
        let schema = m.channel.schema.as_ref().unwrap();
        match m.channel.topic.as_str() {
            "/camera" => {
                assert_eq!(schema.name, "foxglove.CompressedImage");
                let ns = m.log_time;
                assert_eq!(
                    v["timestamp"],
                    json!({"sec": ns / 1_000_000_000, "nsec": ns % 1_000_000_000})
                );
                assert_eq!(decode_png(&v), frame(0.0).image);
            }
            "/perception" => {
                assert_eq!(schema.name, "culturesim.Perception");
                assert_eq!(
                    v,
                    json!({"t_s": m.log_time as f64 / 1e9, "left_fraction": 0.25,
                           "right_fraction": 0.0, "left": true, "right": false})
                );
            }
            other => panic!("unexpected message on {other}"),
        }
        *counts.entry(m.channel.topic.clone()).or_default() += 1;
    }
    assert_eq!(counts["/camera"], 3);
    assert_eq!(counts["/perception"], 4);
    // Every channel is declared, the unused ones empty.
    let summary = mcap::Summary::read(&bytes).unwrap().unwrap();
    let declared: Vec<&str> = {
        let mut v: Vec<&str> = summary
            .channels
            .values()
            .map(|c| c.topic.as_str())
            .collect();
        v.sort();
        v
    };
    let mut all = TOPICS.to_vec();
    all.sort();
    assert_eq!(declared, all);
    assert_eq!(summary.stats.unwrap().message_count, 7);
}
