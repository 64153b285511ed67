#!/usr/bin/env bash
# session 9: the four rows x 2 seeds do not fit the session (BAAT's policy + eval take ~40 min wall each on this
# 2-core machine with two jobs): the baat_hlgauss pipelines are stopped when they start, so act runs next.
while pgrep -f "outputs/s9/run3.sh" > /dev/null; do
  pkill -f "job_name=baat_hlgauss" && echo "stopped baat_hlgauss $(date)"
  sleep 15
done
