-- wrk script for scripts/wrk-load.sh: every connection loops
-- POST /v1/selections -> POST /v1/outcomes for a selection it got, with an
-- Idempotency-Key, success drawn with p = 0.7, objects drawn from the
-- paper's ten test objects (as `suitgraph load` does, but from wrk's C
-- client, which costs the shared CPU far less than the in-binary clients).
local objects = {"Banana", "Orange", "Strawberry", "CrackerBox", "TomatoCan",
  "MustardContainer", "Pitcher", "WineGlass", "Baseball", "Racquetball"}
local threads = {}
local counter = 0

function setup(thread)
  counter = counter + 1
  thread:set("tid", counter)
  table.insert(threads, thread)
end

function init(args)
  -- Selections answered and not yet reported, oldest first.
  due = {}
  selects, reports, failures, sequence = 0, 0, 0, 0
  run = os.time()
  math.randomseed(run + tid)
  wrk.headers["Content-Type"] = "application/json"
end

function request()
  local id = table.remove(due, 1)
  if id then
    sequence = sequence + 1
    local success = math.random() < 0.7 and "true" or "false"
    local headers = {["Content-Type"] = "application/json",
      ["Idempotency-Key"] = string.format("wrk-%d-%d-%d", run, tid, sequence)}
    return wrk.format("POST", "/v1/outcomes", headers,
      string.format('{"selection_id":%s,"success":%s,"robot_id":"wrk-%d"}', id, success, tid))
  end
  local object = objects[math.random(#objects)]
  return wrk.format("POST", "/v1/selections", nil,
    string.format('{"action":"grasp","mode":"load-test","object_class":"%s","robot_id":"wrk-%d"}', object, tid))
end

function response(status, headers, body)
  if status == 201 then
    local id = string.match(body, '^{"selection_id":(%d+)')
    if id then
      selects = selects + 1
      -- A decision of none has no model to report on.
      if not string.find(body, '"decision":"none"', 1, true) then
        table.insert(due, id)
      end
    else
      reports = reports + 1
    end
  else
    failures = failures + 1
  end
end

function done(summary, latency, requests)
  local s, r, f = 0, 0, 0
  for _, t in ipairs(threads) do
    s = s + t:get("selects")
    r = r + t:get("reports")
    f = f + t:get("failures")
  end
  local seconds = summary.duration / 1e6
  io.write(string.format("cycles/s %.1f  selections %d  outcomes %d  non-201 %d  errors %d\n",
    r / seconds, s, r, f, summary.errors.connect + summary.errors.read +
    summary.errors.write + summary.errors.status + summary.errors.timeout))
  io.write(string.format("latency ms p50 %.2f  p95 %.2f  p99 %.2f  max %.2f\n",
    latency:percentile(50) / 1000, latency:percentile(95) / 1000,
    latency:percentile(99) / 1000, latency.max / 1000))
end
