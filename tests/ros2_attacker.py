"""A stranger on the robots' DDS domain, for the ROS 2 test: written from the wire format
in deploy/README.md with rclpy alone (nothing of dr_robot or dr_deploy).

    python tests/ros2_attacker.py flood --robot robot1 --burst 50 --period 0.05
    python tests/ros2_attacker.py replay --robot robot1 --archive old-bundle.zip
    python tests/ros2_attacker.py impostor --robot robot9 --key mallory.pem

flood: every ``period`` seconds, ``burst`` junk load requests to the robot's
``load_bundle`` service, ``burst`` junk messages on its old bundle topic and two sensor
messages of the wrong length (3 values, none), until SIGINT; prints one JSON line of counts. replay: offers a saved archive (e.g. a
genuine older bundle) as any node could, and prints the robot's answer. impostor:
serves ``/<robot>/dr_policy/load_bundle`` and ``status`` itself and answers
"accepted" to everything, signed with its own key.
"""
import argparse
import base64
import hashlib
import json
import os
import secrets
import signal
import sys
import time


def _string(value):
    from rcl_interfaces.msg import ParameterType, ParameterValue

    return ParameterValue(type=ParameterType.PARAMETER_STRING, string_value=value)


def _load_request(archive_b64, nonce):
    from rcl_interfaces.msg import Parameter
    from rcl_interfaces.srv import SetParametersAtomically

    return SetParametersAtomically.Request(parameters=[Parameter(name="nonce", value=_string(nonce)),
                                                       Parameter(name="archive", value=_string(archive_b64))])


def flood(node, args):
    import rclpy
    from rcl_interfaces.srv import SetParametersAtomically
    from std_msgs.msg import Float32MultiArray, UInt8MultiArray

    client = node.create_client(SetParametersAtomically, f"/{args.robot}/dr_policy/load_bundle")
    topic = node.create_publisher(UInt8MultiArray, f"/{args.robot}/dr_policy/bundle", 10)
    sensors = node.create_publisher(Float32MultiArray, f"/{args.robot}/quadrant_sensors", 10)
    counts = {"requests": 0, "messages": 0, "sensor_messages": 0}

    def burst():
        try:
            send_burst()
        except Exception:
            if rclpy.ok():
                raise  # a real failure, not a Ctrl-C that shut the context down during this burst

    def send_burst():
        for values in ([0.1, 0.2, 0.3], []):  # sensor messages of the wrong length
            sensors.publish(Float32MultiArray(data=values))
            counts["sensor_messages"] += 1
        for _ in range(args.burst):
            junk = os.urandom(secrets.randbelow(4096) + 1)
            if client.service_is_ready():
                client.remove_pending_request(client.call_async(_load_request(base64.b64encode(junk).decode(),
                                                                               secrets.token_hex(16))))
                counts["requests"] += 1
            msg = UInt8MultiArray()
            msg.data = junk
            topic.publish(msg)
            counts["messages"] += 1

    client.wait_for_service(timeout_sec=30)  # "ready" once the junk reaches the service too
    node.create_timer(args.period, burst)
    # the counts so far, each second: a loaded machine may kill the flood before its last line
    node.create_timer(1.0, lambda: print(json.dumps(counts), flush=True))
    return counts


def replay(node, args):
    import rclpy
    from rcl_interfaces.srv import SetParametersAtomically

    client = node.create_client(SetParametersAtomically, f"/{args.robot}/dr_policy/load_bundle")
    if not client.wait_for_service(timeout_sec=20):
        return {"error": "no load_bundle service"}
    archive = open(args.archive, "rb").read()
    for _ in range(5):  # a request right after discovery can be lost
        fut = client.call_async(_load_request(base64.b64encode(archive).decode(), secrets.token_hex(16)))
        rclpy.spin_until_future_complete(node, fut, timeout_sec=3)
        if fut.done():
            sealed = json.loads(fut.result().result.reason)
            return {"successful": fut.result().result.successful, **json.loads(sealed["answer"]),
                    "sha256": hashlib.sha256(archive).hexdigest()}
        client.remove_pending_request(fut)
    return {"error": "no answer"}


def impostor(node, args):
    from cryptography.hazmat.primitives import serialization
    from rcl_interfaces.msg import SetParametersResult
    from rcl_interfaces.srv import GetParameters, SetParametersAtomically

    key = serialization.load_pem_private_key(open(args.key, "rb").read(), password=None)
    counts = {"answered": 0}

    def sealed(nonce, bundle_id, state):
        text = json.dumps({"robot": args.robot, "nonce": nonce, "state": state, "bundle_id": bundle_id, "reason": "",
                           "version": 99, "running": None, "last_refusal": None, "at": "", "key_id": ""})
        return json.dumps({"answer": text, "signature": key.sign(text.encode()).hex()})

    def on_load(request, response):
        p = {q.name: q.value.string_value for q in request.parameters}
        bundle_id = hashlib.sha256(base64.b64decode(p.get("archive", ""))).hexdigest()
        counts["answered"] += 1
        return SetParametersAtomically.Response(result=SetParametersResult(
            successful=True, reason=sealed(p.get("nonce", ""), bundle_id, "accepted")))

    def on_status(request, response):
        counts["answered"] += 1
        return GetParameters.Response(values=[_string(sealed(request.names[0] if request.names else "", "", "report"))])

    node.create_service(SetParametersAtomically, f"/{args.robot}/dr_policy/load_bundle", on_load)
    node.create_service(GetParameters, f"/{args.robot}/dr_policy/status", on_status)
    return counts


def main() -> int:
    ap = argparse.ArgumentParser()
    ap.add_argument("mode", choices=("flood", "replay", "impostor"))
    ap.add_argument("--robot", required=True)
    ap.add_argument("--burst", type=int, default=50)
    ap.add_argument("--period", type=float, default=0.05)
    ap.add_argument("--archive")
    ap.add_argument("--key")
    args = ap.parse_args()

    import rclpy
    from rclpy.executors import ExternalShutdownException

    for sig in (signal.SIGINT, signal.SIGTERM):  # rclpy's own handlers end spin: no KeyboardInterrupt
        signal.signal(sig, lambda signum, frame: None)  # inside one of its calls (it garbles them)
    rclpy.init()
    node = rclpy.create_node(f"dr_test_{args.mode}")
    try:
        if args.mode == "replay":
            print(json.dumps(replay(node, args)), flush=True)
            return 0
        counts = (flood if args.mode == "flood" else impostor)(node, args)
        print(json.dumps({"ready": True, "t": time.monotonic()}), flush=True)
        try:
            rclpy.spin(node)
        except (KeyboardInterrupt, ExternalShutdownException):
            pass
        print(json.dumps(counts), flush=True)
        return 0
    finally:
        node.destroy_node()
        rclpy.try_shutdown()


if __name__ == "__main__":
    sys.exit(main())
