"""A Python client of lprnet-server: points streamed as the C++ client streams them."""
import json
import os
from typing import Callable, Iterable, Iterator, Optional, Sequence, Union

import grpc
import numpy as np
from google.protobuf import json_format

from lprnet.v1 import points_pb2, service_pb2, service_pb2_grpc
from lprnet_client import health_pb2, health_pb2_grpc
from lprnet_client.las import Cloud, read_las

POINTS_PER_CHUNK = 40000  # as the C++ client (proto/include/lprnet/wire/wire.h): < 1 MiB a chunk
_FINISHED = {service_pb2.JOB_SUCCEEDED, service_pb2.JOB_FAILED, service_pb2.JOB_CANCELLED}

CloudLike = Union[str, os.PathLike, Cloud]


def _as_cloud(c: CloudLike) -> Cloud:
    return c if isinstance(c, Cloud) else read_las(c)


def _round_half_away(v: np.ndarray) -> np.ndarray:
    # std::round, which the C++ client uses for the chunk origin (numpy rounds half to even).
    return np.sign(v) * np.floor(np.abs(v) + 0.5)


def _header(cloud: Cloud, role, name: str) -> points_pb2.CloudHeader:
    return points_pb2.CloudHeader(role=role, crs=cloud.crs, vertical_crs=cloud.vertical_crs,
                                  linear_unit_m=cloud.linear_unit_m,
                                  expected_points=len(cloud), name=name)


def chunks(cloud: Cloud, role, index: int = 0) -> Iterator[points_pb2.PointChunk]:
    """The cloud as wire chunks: float32 offsets from each chunk's rounded box centre."""
    for seq, begin in enumerate(range(0, len(cloud), POINTS_PER_CHUNK)):
        end = min(len(cloud), begin + POINTS_PER_CHUNK)
        xyz = cloud.xyz[begin:end]
        origin = _round_half_away(0.5 * (xyz.min(axis=0) + xyz.max(axis=0)))
        c = points_pb2.PointChunk(role=role, cloud=index, sequence=seq, origin_x=origin[0],
                                  origin_y=origin[1], origin_z=origin[2],
                                  xyz=(xyz - origin).astype("<f4").tobytes())
        if cloud.intensity is not None:
            c.intensity = cloud.intensity[begin:end].astype("<u2").tobytes()
        if cloud.classification is not None:
            c.classification = cloud.classification[begin:end].astype(np.uint8).tobytes()
        if cloud.rgb is not None:
            c.rgb = cloud.rgb[begin:end].astype("<u2").tobytes()
        if cloud.number_of_returns is not None:
            c.number_of_returns = cloud.number_of_returns[begin:end].astype(np.uint8).tobytes()
        yield c


def _enum(enum_type, value: str) -> int:
    """'icp-plane' -> METHOD_ICP_PLANE: the CLI's names, upper-cased behind the enum's prefix."""
    names = [v.name for v in enum_type.DESCRIPTOR.values if not v.name.endswith("UNSPECIFIED")]
    prefix = os.path.commonprefix(names)
    prefix = prefix[:prefix.rfind("_") + 1]
    name = prefix + str(value).upper().replace("-", "_")
    if name not in names:
        choices = ", ".join(n[len(prefix):].lower().replace("_", "-") for n in names)
        raise ValueError(f"{value!r} is not one of {choices}")
    return enum_type.Value(name)


_SETTING_ENUMS = {"coarse": service_pb2.CoarseMode, "method": service_pb2.Method,
                  "icp_metric": service_pb2.IcpMetric, "surface_match": service_pb2.SurfaceMatch,
                  "accept": service_pb2.Verdict, "transform": service_pb2.TransformKind}


def settings(**kw) -> service_pb2.RegisterSettings:
    """RegisterSettings from keyword arguments named as its fields (enums by their CLI names)."""
    s = service_pb2.RegisterSettings()
    fields = s.DESCRIPTOR.fields_by_name
    for key, value in kw.items():
        if key not in fields or fields[key].name.startswith("reserved"):
            raise TypeError(f"unknown register setting {key!r} (one of: {', '.join(fields)})")
        setattr(s, key, _enum(_SETTING_ENUMS[key], value) if key in _SETTING_ENUMS and
                isinstance(value, str) else value)
    return s


class Client:
    """One channel to a server; token and TLS roots as lprnet-client takes them."""

    def __init__(self, server: str = "127.0.0.1:50051", token: Optional[str] = None,
                 root_certificates: Optional[bytes] = None, timeout: float = 600.0):
        options = [("grpc.max_receive_message_length", 64 << 20)]
        if root_certificates is not None:
            self._channel = grpc.secure_channel(
                server, grpc.ssl_channel_credentials(root_certificates), options)
        else:
            self._channel = grpc.insecure_channel(server, options)
        token = token if token is not None else os.environ.get("LPRNET_TOKEN")
        self._metadata = [("authorization", f"Bearer {token}")] if token else []
        self._timeout = timeout
        self._registration = service_pb2_grpc.RegistrationStub(self._channel)
        self._training = service_pb2_grpc.TrainingStub(self._channel)
        self._models = service_pb2_grpc.ModelsStub(self._channel)
        self._health = health_pb2_grpc.HealthStub(self._channel)

    def close(self):
        self._channel.close()

    def __enter__(self):
        return self

    def __exit__(self, *exc):
        self.close()

    def health(self, service: str = "") -> str:
        """The server's serving status: 'SERVING', 'NOT_SERVING', ..."""
        r = self._health.Check(health_pb2.HealthCheckRequest(service=service),
                               timeout=min(self._timeout, 10.0), metadata=self._metadata)
        return health_pb2.HealthCheckResponse.ServingStatus.Name(r.status)

    def register(self, source: CloudLike, target: CloudLike, model: str = "", **kw) -> dict:
        """Registers SOURCE onto TARGET; returns the report `lprnet register --json` prints.

        Keyword arguments are RegisterSettings fields (learned=True, coarse="off", ...).
        """
        src, dst = _as_cloud(source), _as_cloud(target)
        header = service_pb2.RegisterHeader(
            settings=settings(**kw), model=model,
            source=_header(src, points_pb2.ROLE_SOURCE, "source"),
            target=_header(dst, points_pb2.ROLE_TARGET, "target"))

        def requests():
            yield service_pb2.RegisterRequest(header=header)
            for c in chunks(src, points_pb2.ROLE_SOURCE):
                yield service_pb2.RegisterRequest(chunk=c)
            for c in chunks(dst, points_pb2.ROLE_TARGET):
                yield service_pb2.RegisterRequest(chunk=c)

        r = self._registration.Register(requests(), timeout=self._timeout,
                                        metadata=self._metadata)
        return json.loads(r.report_json)

    def train(self, clouds: Sequence[CloudLike], name: str, wait: bool = True,
              progress: Optional[Callable[[dict], None]] = None, **kw) -> dict:
        """Uploads unlabelled clouds and trains version N+1 of NAME (self-supervised).

        Keyword arguments are TrainHeader fields (base_model, steps, learning_rate, seed,
        make_default, ...). With wait, follows the job to its end, calling progress(job) on each
        update, and returns the final job; else returns the queued job.
        """
        loaded = [_as_cloud(c) for c in clouds]
        header = service_pb2.TrainHeader(name=name, **kw)
        for i, c in enumerate(loaded):
            header.clouds.append(_header(c, points_pb2.ROLE_TRAINING, f"cloud {i}"))

        def requests():
            yield service_pb2.TrainRequest(header=header)
            for i, c in enumerate(loaded):
                for chunk in chunks(c, points_pb2.ROLE_TRAINING, i):
                    yield service_pb2.TrainRequest(chunk=chunk)

        job = self._training.Train(requests(), timeout=self._timeout, metadata=self._metadata)
        return self.watch(job.id, progress) if wait else _job(job)

    def watch(self, job_id: str, progress: Optional[Callable[[dict], None]] = None) -> dict:
        """Follows a job until it ends; returns its last state."""
        last = None
        for job in self._training.WatchJob(service_pb2.JobRef(id=job_id),
                                           metadata=self._metadata):
            last = _job(job)
            if progress:
                progress(last)
            if job.state in _FINISHED:
                break
        if last is None:
            last = _job(self._training.GetJob(service_pb2.JobRef(id=job_id),
                                              timeout=self._timeout, metadata=self._metadata))
        return last

    def models(self) -> list:
        """The server's models, one dict per version."""
        r = self._models.ListModels(service_pb2.ListModelsRequest(), timeout=self._timeout,
                                    metadata=self._metadata)
        return [json_format.MessageToDict(m, preserving_proto_field_name=True) for m in r.models]


def _job(job) -> dict:
    return json_format.MessageToDict(job, preserving_proto_field_name=True,
                                     including_default_value_fields=True)


def register(source_path: CloudLike, target_path: CloudLike,
             server: str = "127.0.0.1:50051", **settings_and_model) -> dict:
    """One registration through a fresh channel (see Client.register)."""
    with Client(server) as c:
        return c.register(source_path, target_path, **settings_and_model)


def health(server: str = "127.0.0.1:50051") -> str:
    with Client(server) as c:
        return c.health()


def train(paths: Iterable[CloudLike], name: str, server: str = "127.0.0.1:50051", **kw) -> dict:
    with Client(server) as c:
        return c.train(list(paths), name, **kw)
