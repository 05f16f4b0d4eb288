# Prometheus alerting rules for a shelf-fleet coordinator's /metrics
# (scrape it as job "shelf-fleet"). Checked by `promtool check rules` and
# `promtool test rules shelf-fleet.rules.test.yml` in the tests.
groups:
  - name: shelf-fleet
    rules:
      - alert: ShelfFleetCoordinatorDown
        expr: up{job="shelf-fleet"} == 0
        for: 1m
        labels:
          severity: page
        annotations:
          summary: "The coordinator {{ $labels.instance }} does not answer its /metrics"
          description: "No jobs are dispatched and the dashboard is dark while it is down."

      - alert: ShelfFleetRobotAtFault
        expr: shelf_robots{status="fault"} > 0
        for: 2m
        labels:
          severity: warning
        annotations:
          summary: "{{ $value }} robot(s) report a fault"
          description: "A robot at fault takes no jobs; see the fleet page for its last error."

      - alert: ShelfFleetRobotOffline
        expr: shelf_robots{status="offline"} > 0
        for: 5m
        labels:
          severity: warning
        annotations:
          summary: "{{ $value }} robot(s) offline for 5 minutes"
          description: "Their jobs were re-queued; check the robot's power and network."

      - alert: ShelfFleetJobsFailed
        # The failed jobs' gauge only grows; how much it grew in 15 minutes
        # (max minus min: no extrapolation, a whole number).
        expr: max_over_time(shelf_jobs{state="failed"}[15m]) - min_over_time(shelf_jobs{state="failed"}[15m]) > 0
        labels:
          severity: warning
        annotations:
          summary: "{{ $value }} job(s) failed in the last 15 minutes"
          description: "Each failed job keeps its reason; retry it from the jobs page or `coordinator job retry`."

      - alert: ShelfFleetShelvesToRestock
        expr: shelf_shelves_to_restock > 0
        for: 10m
        labels:
          severity: info
        annotations:
          summary: "Store {{ $labels.store }}: {{ $value }} shelf(s) below the restock threshold with no job"
          description: "Schedule a fill from the shelves page, or let an audit queue one."

      - alert: ShelfFleetQueueBacklog
        expr: shelf_queue_depth > 50
        for: 15m
        labels:
          severity: warning
        annotations:
          summary: "{{ $value }} jobs have waited for a robot for 15 minutes"
          description: "The robots cannot keep up, are charging, or none can take these jobs (see each job's waiting reason)."

      - alert: ShelfFleetDispatchSlow
        expr: histogram_quantile(0.99, sum by (le) (rate(shelf_dispatch_seconds_bucket[5m]))) > 0.05
        for: 10m
        labels:
          severity: warning
        annotations:
          summary: "Dispatch p99 is {{ $value | humanizeDuration }}"
          description: "The fleet loop is slow to turn events into commands (the benchmark's p99 is under 2 ms)."

      - alert: ShelfFleetLoopSaturated
        expr: shelf_loop_queue_depth / shelf_loop_queue_capacity > 0.8
        for: 1m
        labels:
          severity: warning
        annotations:
          summary: "The fleet loop's request queue is {{ $value | humanizePercentage }} full"

      - alert: ShelfFleetRequestsShed
        expr: rate(shelf_shed_requests_total[5m]) > 0
        labels:
          severity: warning
        annotations:
          summary: "HTTP requests are being shed (503) at {{ $value }} per second"

      - alert: ShelfFleetCommandsDropped
        expr: rate(shelf_commands_dropped_total[5m]) > 0
        for: 5m
        labels:
          severity: warning
        annotations:
          summary: "Commands to robots are dropped at {{ $value }} per second: a robot's link is stalled"
          description: "The fleet repeats dropped commands, so jobs go on, slower; see the refusal log for the robot."

      - alert: ShelfFleetStoreFlushFailing
        expr: rate(shelf_store_flush_failures_total[5m]) > 0
        labels:
          severity: page
        annotations:
          summary: "The store cannot flush: nothing new is acknowledged"
          description: "Replies, report acknowledgements and commands wait for the disk (full, read-only or failing); see the coordinator's log."

      - alert: ShelfFleetChainConflict
        expr: increase(shelf_chain_siblings_total[1h]) > 0
        labels:
          severity: warning
        annotations:
          summary: "A program version was made at two sites while they were cut off"
          description: "Both are kept; each site runs the one it stored first. See `coordinator chain` or the Chain page, and settle it with a new version."

      - alert: ShelfFleetMessagesRefused
        expr: rate(shelf_rejected_messages_total[5m]) > 1
        for: 5m
        labels:
          severity: warning
        annotations:
          summary: "{{ $value }} malformed or forged robot messages per second"
          description: "A robot with wrong software, or someone on the link; see shelf_refusals_total by reason."

      - alert: ShelfFleetStoreCorrupt
        expr: shelf_store_corrupt_records_total > 0
        labels:
          severity: page
        annotations:
          summary: "{{ $value }} store record(s) failed their checksum"
          description: "Run `coordinator store verify` and restore from a backup (docs/RELIABILITY.md)."
