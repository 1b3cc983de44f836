//! `--live` through the real binary: a plain WebSocket client (tungstenite) connects to the
//! printed URL, speaks Foxglove's WebSocket protocol (subscribe to `/scene`), receives
//! scene updates, and sees the connection closed when the command ends.
use std::io::{BufRead, BufReader};
use std::net::TcpStream;
use std::process::{Child, ChildStdout, Command, Stdio};
use std::sync::mpsc;
use std::time::{Duration, Instant};

use foxglove::messages::SceneUpdate;
use foxglove::Decode;
use tungstenite::client::IntoClientRequest;
use tungstenite::stream::MaybeTlsStream;
use tungstenite::{Message, WebSocket};

/// Foxglove's WebSocket subprotocol (as the Foxglove app asks for it).
const SUBPROTOCOL: &str = "foxglove.sdk.v1";
/// Opcode of a message-data frame from the server.
const MESSAGE_DATA: u8 = 0x01;

type Socket = WebSocket<MaybeTlsStream<TcpStream>>;

/// Starts `mamic args...` and returns it with the live-view URL it prints.
fn start(args: &[&str]) -> (Child, String) {
    let mut child = Command::new(env!("CARGO_BIN_EXE_mamic"))
        .args(args)
        .stdout(Stdio::piped())
        .stderr(Stdio::inherit())
        .spawn()
        .unwrap();
    let stdout = child.stdout.take().unwrap();
    let url = read_url(stdout);
    (child, url)
}

/// Reads stdout until the `live view: ws://...` line (on a thread, so that a command that
/// never prints it fails the test instead of hanging it); the rest is drained.
fn read_url(stdout: ChildStdout) -> String {
    let (tx, rx) = mpsc::channel();
    std::thread::spawn(move || {
        let mut sent = false;
        for line in BufReader::new(stdout).lines().map_while(Result::ok) {
            if !sent {
                if let Some(rest) = line.strip_prefix("live view: ws://") {
                    let url = format!("ws://{}", rest.split_whitespace().next().unwrap());
                    tx.send(url).unwrap();
                    sent = true;
                }
            }
        }
    });
    rx.recv_timeout(Duration::from_secs(120))
        .expect("the command printed no live-view URL")
}

fn connect(url: &str) -> Socket {
    let mut request = url.into_client_request().unwrap();
    request
        .headers_mut()
        .insert("Sec-WebSocket-Protocol", SUBPROTOCOL.parse().unwrap());
    let (socket, response) = tungstenite::connect(request).unwrap();
    assert_eq!(
        response.headers()["Sec-WebSocket-Protocol"],
        SUBPROTOCOL,
        "the server speaks Foxglove's protocol"
    );
    if let MaybeTlsStream::Plain(stream) = socket.get_ref() {
        stream
            .set_read_timeout(Some(Duration::from_secs(60)))
            .unwrap();
    }
    socket
}

/// Waits for the channel advertisement and subscribes to `/scene` as subscription 1.
fn subscribe_to_scene(socket: &mut Socket) {
    let start = Instant::now();
    while start.elapsed() < Duration::from_secs(60) {
        let Message::Text(text) = socket.read().unwrap() else {
            continue;
        };
        let message: serde_json::Value = serde_json::from_str(&text).unwrap();
        if message["op"] != "advertise" {
            continue;
        }
        let channels = message["channels"].as_array().unwrap();
        let scene = channels
            .iter()
            .find(|c| c["topic"] == "/scene")
            .expect("/scene is advertised");
        assert_eq!(scene["schemaName"], "foxglove.SceneUpdate");
        assert_eq!(scene["encoding"], "protobuf");
        let subscribe = serde_json::json!({
            "op": "subscribe",
            "subscriptions": [{"id": 1, "channelId": scene["id"]}],
        });
        socket
            .send(Message::Text(subscribe.to_string().into()))
            .unwrap();
        return;
    }
    panic!("no channel advertisement within a minute");
}

/// Receives scene updates until `wanted` arrived, then reads on until the server closes
/// the connection. Returns the updates received in all.
fn receive_until_closed(socket: &mut Socket, wanted: usize) -> Vec<SceneUpdate> {
    let mut updates = Vec::new();
    loop {
        match socket.read() {
            Ok(Message::Binary(data)) => {
                assert_eq!(data[0], MESSAGE_DATA, "a message-data frame");
                let subscription = u32::from_le_bytes(data[1..5].try_into().unwrap());
                assert_eq!(subscription, 1);
                // 1 opcode + 4 subscription id + 8 timestamp, then the protobuf payload.
                updates.push(SceneUpdate::decode(&data[13..]).unwrap());
            }
            Ok(Message::Close(_)) => {}
            Ok(_) => {}
            Err(tungstenite::Error::ConnectionClosed) | Err(tungstenite::Error::AlreadyClosed) => {
                break
            }
            Err(tungstenite::Error::Protocol(
                tungstenite::error::ProtocolError::ResetWithoutClosingHandshake,
            )) => panic!("the server went away without closing the connection"),
            Err(other) => panic!("reading from the live view: {other}"),
        }
    }
    assert!(
        updates.len() >= wanted,
        "received {} scene updates, wanted at least {wanted}",
        updates.len()
    );
    updates
}

fn wait_ok(mut child: Child) {
    let status = child.wait().unwrap();
    assert!(status.success(), "the command failed: {status}");
}

#[test]
fn record_live_plays_the_episode_to_a_subscribed_client_and_closes_cleanly() {
    let (child, url) = start(&["record", "push", "--expert", "--live", "--live-port", "0"]);
    let mut socket = connect(&url);
    subscribe_to_scene(&mut socket);
    let updates = receive_until_closed(&mut socket, 51);
    assert_eq!(updates.len(), 51, "every frame of the episode, once");
    let ids: Vec<&str> = updates[0].entities.iter().map(|e| e.id.as_str()).collect();
    assert!(
        ["table", "arm", "gripper", "object", "target"]
            .iter()
            .all(|id| ids.contains(id)),
        "{ids:?}"
    );
    wait_ok(child);
}

#[test]
fn train_live_streams_rollouts_while_training_and_closes_with_the_run() {
    let dir = std::env::temp_dir().join(format!("mamic-live-train-{}", std::process::id()));
    let _ = std::fs::remove_dir_all(&dir);
    let out = dir.to_str().unwrap();
    let (child, url) = start(&[
        "train",
        "reach",
        "--epochs",
        "4",
        "--workers",
        "1",
        "--set",
        "schedule.cycles_per_epoch=3",
        "--set",
        "schedule.test_episodes_per_worker=1",
        "--out",
        out,
        "--live",
        "--live-port",
        "0",
    ]);
    let mut socket = connect(&url);
    subscribe_to_scene(&mut socket);
    receive_until_closed(&mut socket, 1);
    wait_ok(child);
    assert!(dir.join("checkpoint_latest.safetensors").is_file());
    std::fs::remove_dir_all(&dir).ok();
}
