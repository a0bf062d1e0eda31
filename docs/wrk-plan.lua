-- wrk script: POST /v1/plans with the load generator's 10-waypoint document.
--   wrk -t2 -c64 -d10s --latency -s docs/wrk-plan.lua http://127.0.0.1:8080/v1/plans
-- Prints the number of answers other than 2xx/3xx at the end; it should be 0.
wrk.method = "POST"
wrk.headers["Content-Type"] = "application/json"
wrk.body = '{"waypoints": [[0,0,0],[1,0,0.5],[1.5,1,1],[1,2,1.5],[0,2.5,1.5],'
  .. '[-1,2,1.2],[-1.5,1,1],[-1,0,1.4],[0,-0.5,1.8],[1,0,2]]}'

done = function(summary, latency, requests)
  io.write(string.format("requests %d, non-2xx/3xx answers %d\n",
    summary.requests, summary.errors.status))
end
