"""The mine's telemetry side of tests/mqtt.rs, written against Eclipse paho-mqtt (not our
code): subscribes to a topic filter as the office's broker user, says when the broker has
granted the subscription (a ready file), keeps every message (topic, payload text, QoS)
until a stop file appears, and can first publish as another user to see what the broker's
ACL does with it (MQTT 5, so the broker says so in the PUBACK's reason code).

Usage: python3 mqtt_subscriber.py job.json
job: {"host", "port", "user", "password", "filter", "ready", "stop", "out", "timeout_s",
      "publish_as": {"user", "password", "topic", "payload"} | null}
"""

import json
import os
import sys
import threading
import time

import paho.mqtt.client as mqtt
from paho.mqtt.enums import CallbackAPIVersion


def main():
    job = json.load(open(sys.argv[1]))
    got = []
    granted = threading.Event()
    lock = threading.Lock()

    def on_connect(client, userdata, flags, reason, properties):
        if reason.is_failure:
            print(f"subscriber: connect refused: {reason}", file=sys.stderr)
            return
        client.subscribe(job["filter"], qos=2)

    def on_subscribe(client, userdata, mid, reasons, properties):
        if all(not r.is_failure for r in reasons):
            granted.set()
        else:
            print(f"subscriber: subscription refused: {reasons}", file=sys.stderr)

    def on_message(client, userdata, msg):
        with lock:
            got.append(
                {"topic": msg.topic, "text": msg.payload.decode("utf-8"), "qos": msg.qos}
            )

    sub = mqtt.Client(
        CallbackAPIVersion.VERSION2,
        client_id="office-test-subscriber",
        protocol=mqtt.MQTTv5,
    )
    sub.username_pw_set(job["user"], job["password"])
    sub.on_connect = on_connect
    sub.on_subscribe = on_subscribe
    sub.on_message = on_message
    sub.connect(job["host"], job["port"])
    sub.loop_start()
    if not granted.wait(30):
        sys.exit("subscriber: no SUBACK in 30 s")

    result = {}
    pa = job.get("publish_as")
    if pa:
        acked = threading.Event()
        codes = []

        def on_publish(client, userdata, mid, reason, properties):
            codes.append(reason.value)
            acked.set()

        pub = mqtt.Client(
            CallbackAPIVersion.VERSION2,
            client_id="test-publisher-" + pa["user"],
            protocol=mqtt.MQTTv5,
        )
        pub.username_pw_set(pa["user"], pa["password"])
        pub.on_publish = on_publish
        pub.connect(job["host"], job["port"])
        pub.loop_start()
        pub.publish(pa["topic"], pa["payload"], qos=1)
        if not acked.wait(30):
            sys.exit("publisher: no PUBACK in 30 s")
        pub.disconnect()
        pub.loop_stop()
        result["publish_as_reason"] = codes[0]

    open(job["ready"], "w").write("subscribed\n")
    deadline = time.time() + job["timeout_s"]
    while not os.path.exists(job["stop"]):
        if time.time() > deadline:
            sys.exit("subscriber: no stop file in time")
        time.sleep(0.1)
    # What the broker still holds for us arrives within a moment of the stop.
    time.sleep(1.0)
    sub.disconnect()
    sub.loop_stop()
    with lock:
        result["messages"] = list(got)
    json.dump(result, open(job["out"], "w"))


if __name__ == "__main__":
    main()
