#!/usr/bin/env python3
"""The Python client (client/python) against a real lprnet-server on loopback.

Run by ctest with LPRNET_BUILD=<build dir>, LPRNET_DATA_DIR=<tests/data> and
PYTHONPATH=<build>/python; fails (never skips) when grpc, protobuf or numpy are missing.
"""
import glob
import json
import os
import re
import subprocess
import tempfile
import time
import unittest

import lprnet_client

BUILD = os.environ["LPRNET_BUILD"]
DATA = os.environ["LPRNET_DATA_DIR"]
LPRNET = os.path.join(BUILD, "core/cli/lprnet")
CLIENT = os.path.join(BUILD, "client/lprnet-client")
SERVER = os.path.join(BUILD, "server/lprnet-server")


class PythonClient(unittest.TestCase):
    @classmethod
    def setUpClass(cls):
        cls.tmp = tempfile.TemporaryDirectory()
        cls.dir = cls.tmp.name
        subprocess.run([LPRNET, "scene", "--seed", "1", cls.dir], check=True,
                       stdout=subprocess.DEVNULL)
        cls.photo = os.path.join(cls.dir, "photo.las")
        cls.lidar = os.path.join(cls.dir, "lidar.las")
        cls.log = open(os.path.join(cls.dir, "server.log"), "w+")
        cls.server = subprocess.Popen(
            [SERVER, "--listen", "127.0.0.1:0", "--model-root", os.path.join(cls.dir, "models")],
            stdout=cls.log, stderr=subprocess.STDOUT)
        deadline = time.time() + 60
        cls.address = None
        while time.time() < deadline and cls.address is None:
            if cls.server.poll() is not None:
                break
            with open(cls.log.name) as f:
                m = re.search(r"listening on (\S+)", f.read())
            cls.address = m.group(1) if m else None
            time.sleep(0.1)
        if cls.address is None:
            cls.server.kill()
            with open(cls.log.name) as f:
                raise RuntimeError("lprnet-server did not start:\n" + f.read())
        cls.client = lprnet_client.Client(cls.address, timeout=300)

    @classmethod
    def tearDownClass(cls):
        cls.client.close()
        cls.server.terminate()
        cls.server.wait(timeout=60)
        cls.log.close()
        cls.tmp.cleanup()

    def cpp_client(self, *args):
        out = subprocess.run([CLIENT, "--server", self.address, *args], check=True,
                             capture_output=True, text=True).stdout
        return json.loads(out)

    def test_health(self):
        self.assertEqual(self.client.health(), "SERVING")
        self.assertEqual(lprnet_client.health(self.address), "SERVING")

    def test_reflection_describes_the_service(self):
        # What grpcurl and other generic tools rely on (README: "Without a client").
        from google.protobuf import descriptor_pb2
        from lprnet_client import reflection_pb2 as rpb, reflection_pb2_grpc as rgrpc
        stub = rgrpc.ServerReflectionStub(self.client._channel)
        asks = [rpb.ServerReflectionRequest(list_services=""),
                rpb.ServerReflectionRequest(file_containing_symbol="lprnet.v1.Registration")]
        replies = list(stub.ServerReflectionInfo(iter(asks), timeout=10))
        names = {s.name for s in replies[0].list_services_response.service}
        self.assertLessEqual({"lprnet.v1.Registration", "lprnet.v1.Training", "lprnet.v1.Models",
                              "grpc.health.v1.Health"}, names)
        files = [descriptor_pb2.FileDescriptorProto.FromString(b)
                 for b in replies[1].file_descriptor_response.file_descriptor_proto]
        methods = {m.name for f in files for s in f.service if s.name == "Registration"
                   for m in s.method}
        self.assertEqual(methods, {"Register", "RegisterFused", "Evaluate"})

    def test_transform_equals_the_cpp_clients(self):
        cpp = self.cpp_client("register", "--source", self.photo, "--target", self.lidar, "--json")
        py = lprnet_client.register(self.photo, self.lidar, server=self.address)
        # The same points on the wire (chunk origins and float32 offsets as the C++ client's),
        # so the same solve, digit for digit.
        self.assertEqual(py["transform"], cpp["transform"])
        self.assertEqual(py["quality"]["verdict"], "good")
        self.assertLess(py["rmse"], py["rmse_initial"])

    def test_settings_reach_the_server(self):
        cpp = self.cpp_client("register", "--source", self.photo, "--target", self.lidar,
                              "--json", "--method", "icp", "--coarse", "off")
        py = self.client.register(self.photo, self.lidar, method="icp", coarse="off")
        self.assertEqual(py["method"], "icp")
        self.assertEqual(py["transform"], cpp["transform"])
        with self.assertRaisesRegex(ValueError, "icp-plane"):
            self.client.register(self.photo, self.lidar, method="no-such-method")
        with self.assertRaisesRegex(TypeError, "unknown register setting"):
            self.client.register(self.photo, self.lidar, no_such_setting=1)
        # The transform kind by its CLI name; a similarity answer carries its scale.
        similar = self.client.register(self.photo, self.lidar, transform="similarity")
        self.assertNotEqual(similar["scale_ppm"], 0.0)
        self.assertLess(abs(similar["scale_ppm"]), 1e4)
        with self.assertRaisesRegex(ValueError, "similarity"):
            self.client.register(self.photo, self.lidar, transform="affine")

    def test_bad_input_is_a_clear_grpc_error(self):
        empty = lprnet_client.Cloud(xyz=lprnet_client.read_las(self.photo).xyz[:0])
        with self.assertRaises(lprnet_client.client.grpc.RpcError) as e:
            self.client.register(empty, self.lidar)
        self.assertEqual(e.exception.code().name, "INVALID_ARGUMENT")
        self.assertIn("source", e.exception.details())

    def test_train_reports_progress_and_the_version_is_listed(self):
        seen = []
        job = self.client.train([self.lidar], "py", steps=6, seed=3,
                                progress=lambda j: seen.append(j))
        self.assertEqual(job["state"], "JOB_SUCCEEDED", job)
        self.assertGreaterEqual(len(seen), 2)
        self.assertEqual(int(seen[-1]["step"]), 6)
        versions = [(m["name"], m["version"]) for m in self.client.models()]
        self.assertIn(("py", job["version"]), versions)

    def test_read_las_agrees_with_lprnet_info(self):
        files = sorted(glob.glob(os.path.join(DATA, "**/*.las"), recursive=True))
        self.assertGreaterEqual(len(files), 3)
        for path in files + [self.photo]:
            info = json.loads(subprocess.run([LPRNET, "info", "--json", path], check=True,
                                             capture_output=True, text=True).stdout)
            cloud = lprnet_client.read_las(path)
            self.assertEqual(len(cloud), info["points"], path)
            for got, want in zip(cloud.xyz.min(axis=0), info["bbox"]["min"]):
                self.assertAlmostEqual(got, want, delta=1e-6, msg=path)
            for got, want in zip(cloud.xyz.max(axis=0), info["bbox"]["max"]):
                self.assertAlmostEqual(got, want, delta=1e-6, msg=path)
            if info.get("crs_wkt") is None and info.get("epsg"):
                self.assertEqual(cloud.crs, "EPSG:%d" % info["epsg"], path)

    def test_laz_and_garbage_are_refused_with_a_reason(self):
        laz = os.path.join(self.dir, "photo.laz")
        subprocess.run([LPRNET, "convert", self.photo, laz], check=True,
                       stdout=subprocess.DEVNULL)
        with self.assertRaisesRegex(ValueError, "LAZ"):
            lprnet_client.read_las(laz)
        junk = os.path.join(self.dir, "junk.las")
        with open(junk, "wb") as f:
            f.write(b"not a point cloud" * 20)
        with self.assertRaisesRegex(ValueError, "LASF"):
            lprnet_client.read_las(junk)
        cut = os.path.join(self.dir, "cut.las")
        with open(self.photo, "rb") as f, open(cut, "wb") as g:
            g.write(f.read()[:5000])
        with self.assertRaisesRegex(ValueError, "truncated"):
            lprnet_client.read_las(cut)


if __name__ == "__main__":
    unittest.main(verbosity=2)
