#!/usr/bin/env python3
"""Registers SOURCE onto TARGET on a running lprnet-server and prints the transform.

  PYTHONPATH=build/python python3 client/python/example.py 127.0.0.1:50051 photo.las lidar.las
"""
import sys

import lprnet_client


def main():
    if len(sys.argv) != 4:
        sys.exit(__doc__.strip())
    server, source, target = sys.argv[1:]
    print("server:", lprnet_client.health(server))
    report = lprnet_client.register(source, target, server=server)
    print("verdict:", report["quality"]["verdict"])
    print("RMSE: %.3f m -> %.3f m" % (report["rmse_initial"], report["rmse"]))
    for row in report["transform"]:
        print(" ".join("%12.6f" % v for v in row))


if __name__ == "__main__":
    main()
