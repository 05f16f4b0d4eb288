# `promtool test rules shelf-fleet.rules.test.yml`: each alert fires on the
# series that should raise it and stays quiet on those that should not.
rule_files:
  - shelf-fleet.rules.yml
evaluation_interval: 1m
tests:
  - interval: 1m
    input_series:
      - series: 'shelf_robots{status="fault", instance="c:8080", job="shelf-fleet"}'
        values: '0 1 1 1 1'
      - series: 'shelf_robots{status="offline", instance="c:8080", job="shelf-fleet"}'
        values: '1 1 1 0 0'
      - series: 'shelf_shelves_to_restock{store="store-a", instance="c:8080", job="shelf-fleet"}'
        values: '2x12 0x4'
      - series: 'shelf_shelves_to_restock{store="store-b", instance="c:8080", job="shelf-fleet"}'
        values: '0x16'
      - series: 'shelf_jobs{state="failed", instance="c:8080", job="shelf-fleet"}'
        values: '0 0 1 1 1'
      - series: 'up{instance="c:8080", job="shelf-fleet"}'
        values: '1 1 0 0 0'
      - series: 'shelf_commands_dropped_total{instance="c:8080", job="shelf-fleet"}'
        values: '0+10x12 120x8'
      - series: 'shelf_store_flush_failures_total{instance="c:8080", job="shelf-fleet"}'
        values: '0x4 0+30x4'
      - series: 'shelf_chain_siblings_total{instance="c:8080", job="shelf-fleet"}'
        values: '0x5 1x100'
    alert_rule_test:
      # A conflict after a WAN cut alerts for the hour after it.
      - eval_time: 4m
        alertname: ShelfFleetChainConflict
        exp_alerts: []
      - eval_time: 10m
        alertname: ShelfFleetChainConflict
        exp_alerts:
          - exp_labels: { severity: warning, instance: "c:8080", job: shelf-fleet }
            exp_annotations:
              summary: "A program version was made at two sites while they were cut off"
              description: "Both are kept; each site runs the one it stored first. See `coordinator chain` or the Chain page, and settle it with a new version."
      - eval_time: 90m
        alertname: ShelfFleetChainConflict
        exp_alerts: []
      - eval_time: 4m
        alertname: ShelfFleetRobotAtFault
        exp_alerts:
          - exp_labels: { severity: warning, status: fault, instance: "c:8080", job: shelf-fleet }
            exp_annotations:
              summary: "1 robot(s) report a fault"
              description: "A robot at fault takes no jobs; see the fleet page for its last error."
      - eval_time: 4m
        alertname: ShelfFleetRobotOffline
        exp_alerts: []
      - eval_time: 4m
        alertname: ShelfFleetCoordinatorDown
        exp_alerts:
          - exp_labels: { severity: page, instance: "c:8080", job: shelf-fleet }
            exp_annotations:
              summary: "The coordinator c:8080 does not answer its /metrics"
              description: "No jobs are dispatched and the dashboard is dark while it is down."
      - eval_time: 11m
        alertname: ShelfFleetShelvesToRestock
        exp_alerts:
          - exp_labels: { severity: info, store: store-a, instance: "c:8080", job: shelf-fleet }
            exp_annotations:
              summary: "Store store-a: 2 shelf(s) below the restock threshold with no job"
              description: "Schedule a fill from the shelves page, or let an audit queue one."
      # Cleared once the shelves are restocked.
      - eval_time: 15m
        alertname: ShelfFleetShelvesToRestock
        exp_alerts: []
      - eval_time: 3m
        alertname: ShelfFleetJobsFailed
        exp_alerts:
          - exp_labels: { severity: warning, state: failed, instance: "c:8080", job: shelf-fleet }
            exp_annotations:
              summary: "1 job(s) failed in the last 15 minutes"
              description: "Each failed job keeps its reason; retry it from the jobs page or `coordinator job retry`."
      # A stalled link drops commands for ten minutes, then recovers.
      - eval_time: 10m
        alertname: ShelfFleetCommandsDropped
        exp_alerts:
          - exp_labels: { severity: warning, instance: "c:8080", job: shelf-fleet }
            exp_annotations:
              summary: "Commands to robots are dropped at 0.16666666666666669 per second: a robot's link is stalled"
              description: "The fleet repeats dropped commands, so jobs go on, slower; see the refusal log for the robot."
      - eval_time: 19m
        alertname: ShelfFleetCommandsDropped
        exp_alerts: []
      - eval_time: 3m
        alertname: ShelfFleetStoreFlushFailing
        exp_alerts: []
      - eval_time: 7m
        alertname: ShelfFleetStoreFlushFailing
        exp_alerts:
          - exp_labels: { severity: page, instance: "c:8080", job: shelf-fleet }
            exp_annotations:
              summary: "The store cannot flush: nothing new is acknowledged"
              description: "Replies, report acknowledgements and commands wait for the disk (full, read-only or failing); see the coordinator's log."
