//! Access control and mutual TLS of the fleet router, with the shipped files of
//! `config/zenoh/`: the real `zenohd` (see `common/zenohd.rs`) started with
//! `router-mtls.json5`, clients from `edge-mtls.json5` and `cloud-mtls.json5`, only the
//! listen/connect endpoints and the certificate paths overridden. The certificates are made here with rcgen: a fleet CA
//! signing `router`, `robot1`, `robot2`, `cloud1`, `operator` and `guest` (an unlisted
//! CN), and a second CA signing `mallory`.
//!
//! Loopback only, free ports, multicast scouting off, every await under a timeout.

#[path = "common/zenohd.rs"]
mod zenohd;

use rcgen::{
    BasicConstraints, CertificateParams, DnType, ExtendedKeyUsagePurpose, IsCa, Issuer, KeyPair,
    KeyUsagePurpose,
};
use sfco_net as net;
use sfco_shared::keys;
use std::future::IntoFuture;
use std::path::{Path, PathBuf};
use std::sync::atomic::{AtomicUsize, Ordering};
use std::sync::Arc;
use std::time::Duration;
use zenoh::{Config, Session};

/// Upper bound of any single await.
const STEP: Duration = Duration::from_secs(10);
/// How long a denied message is given to show up anyway.
const QUIET: Duration = Duration::from_millis(600);

async fn timed<T>(what: &str, fut: impl IntoFuture<Output = T>) -> T {
    tokio::time::timeout(STEP, fut.into_future())
        .await
        .unwrap_or_else(|_| panic!("{what}: timed out after {STEP:?}"))
}

fn shipped(name: &str) -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR"))
        .join("config/zenoh")
        .join(name)
}

/// A fresh directory under the system temp dir, removed on drop.
struct TempDir(PathBuf);

impl TempDir {
    fn new(tag: &str) -> Self {
        let nanos = std::time::SystemTime::now()
            .duration_since(std::time::UNIX_EPOCH)
            .unwrap()
            .as_nanos();
        let dir = std::env::temp_dir().join(format!("sfco-{tag}-{}-{nanos}", std::process::id()));
        std::fs::create_dir_all(&dir).unwrap();
        TempDir(dir)
    }
}

impl Drop for TempDir {
    fn drop(&mut self) {
        let _ = std::fs::remove_dir_all(&self.0);
    }
}

/// The certificates of one test, as PEM files in a temp dir.
struct Pki {
    dir: TempDir,
}

fn ca(cn: &str) -> (rcgen::Certificate, Issuer<'static, KeyPair>) {
    let key = KeyPair::generate().unwrap();
    let mut params = CertificateParams::new(Vec::<String>::new()).unwrap();
    params.distinguished_name.push(DnType::CommonName, cn);
    params.is_ca = IsCa::Ca(BasicConstraints::Unconstrained);
    params.key_usages = vec![
        KeyUsagePurpose::KeyCertSign,
        KeyUsagePurpose::CrlSign,
        KeyUsagePurpose::DigitalSignature,
    ];
    let cert = params.self_signed(&key).unwrap();
    (cert, Issuer::new(params, key))
}

impl Pki {
    fn new() -> Self {
        let dir = TempDir::new("pki");
        let pki = Pki { dir };
        let (fleet_ca, fleet) = ca("sfco fleet CA");
        let (other_ca, other) = ca("somebody else's CA");
        std::fs::write(pki.path("ca.pem"), fleet_ca.pem()).unwrap();
        std::fs::write(pki.path("other-ca.pem"), other_ca.pem()).unwrap();
        pki.leaf("router", &["localhost", "127.0.0.1"], &fleet);
        for cn in ["robot1", "robot2", "cloud1", "operator", "guest"] {
            pki.leaf(cn, &[], &fleet);
        }
        pki.leaf("mallory", &[], &other);
        pki
    }

    fn path(&self, file: &str) -> String {
        self.dir.0.join(file).display().to_string()
    }

    /// Writes `<cn>.pem` and `<cn>-key.pem`, a certificate with common name `cn`.
    fn leaf(&self, cn: &str, sans: &[&str], issuer: &Issuer<'static, KeyPair>) {
        let key = KeyPair::generate().unwrap();
        let sans: Vec<String> = sans.iter().map(|s| s.to_string()).collect();
        let mut params = CertificateParams::new(sans).unwrap();
        params.distinguished_name.push(DnType::CommonName, cn);
        params.key_usages = vec![KeyUsagePurpose::DigitalSignature];
        params.extended_key_usages = vec![
            ExtendedKeyUsagePurpose::ServerAuth,
            ExtendedKeyUsagePurpose::ClientAuth,
        ];
        let cert = params.signed_by(&key, issuer).unwrap();
        std::fs::write(self.path(&format!("{cn}.pem")), cert.pem()).unwrap();
        std::fs::write(self.path(&format!("{cn}-key.pem")), key.serialize_pem()).unwrap();
    }
}

fn set(cfg: &mut Config, key: &str, value: &str) {
    cfg.insert_json5(key, value)
        .unwrap_or_else(|e| panic!("zenoh config {key} = {value}: {e}"));
}

fn json(s: &str) -> String {
    serde_json::to_string(s).unwrap()
}

/// The real router on `127.0.0.1:port`, from the shipped `router-mtls.json5` with this
/// test's certificates.
fn start_router(pki: &Pki, port: u16) -> zenohd::Zenohd {
    let tls = "transport/link/tls";
    let overrides = [
        ("root_ca_certificate", "ca.pem"),
        ("listen_certificate", "router.pem"),
        ("listen_private_key", "router-key.pem"),
    ]
    .map(|(key, file)| format!("{tls}/{key}:{}", json(&pki.path(file))));
    zenohd::Zenohd::start(
        Some(&shipped("router-mtls.json5")),
        &format!("tls/127.0.0.1:{port}"),
        port,
        &overrides,
    )
}

/// A shipped client config (`edge-mtls.json5` or `cloud-mtls.json5`) connecting to
/// `127.0.0.1:port` with the certificate of `cn`.
fn client_config(file: &str, pki: &Pki, port: u16, cn: &str) -> Config {
    let mut cfg = Config::from_file(shipped(file)).expect(file);
    set(
        &mut cfg,
        "connect/endpoints",
        &format!(r#"["tls/127.0.0.1:{port}"]"#),
    );
    let tls = "transport/link/tls";
    set(
        &mut cfg,
        &format!("{tls}/root_ca_certificate"),
        &json(&pki.path("ca.pem")),
    );
    set(
        &mut cfg,
        &format!("{tls}/connect_certificate"),
        &json(&pki.path(&format!("{cn}.pem"))),
    );
    set(
        &mut cfg,
        &format!("{tls}/connect_private_key"),
        &json(&pki.path(&format!("{cn}-key.pem"))),
    );
    cfg
}

async fn open(what: &str, cfg: Config) -> Session {
    timed(what, zenoh::open(cfg))
        .await
        .unwrap_or_else(|e| panic!("{what}: cannot open session: {e}"))
}

/// Router, one planner replica (`cloud1`) serving its queryable, and an `operator`.
struct Fleet {
    pki: Pki,
    port: u16,
    _router: zenohd::Zenohd,
    cloud: Session,
    operator: Session,
    /// Queries that reached the planner's queryable.
    served: Arc<AtomicUsize>,
    _queryable: tokio::task::JoinHandle<()>,
    _token: zenoh::liveliness::LivelinessToken,
}

impl Fleet {
    async fn start() -> Self {
        let pki = Pki::new();
        let port = net::free_port().unwrap();
        let router = start_router(&pki, port);
        let cloud = open(
            "cloud1",
            client_config("cloud-mtls.json5", &pki, port, "cloud1"),
        )
        .await;
        let operator = open(
            "operator",
            client_config("edge-mtls.json5", &pki, port, "operator"),
        )
        .await;

        let queryable = timed(
            "declare queryable",
            cloud.declare_queryable(keys::planner("cloud1").unwrap()),
        )
        .await
        .unwrap();
        let served = Arc::new(AtomicUsize::new(0));
        let count = served.clone();
        let task = tokio::spawn(async move {
            while let Ok(query) = queryable.recv_async().await {
                count.fetch_add(1, Ordering::SeqCst);
                let asked = query
                    .payload()
                    .and_then(|p| p.try_to_string().ok().map(|s| s.into_owned()))
                    .unwrap_or_default();
                let _ = query
                    .reply(query.key_expr().clone(), format!("plan for {asked}"))
                    .await;
            }
        });
        let token = timed(
            "planner token",
            cloud
                .liveliness()
                .declare_token(keys::planner_alive("cloud1").unwrap()),
        )
        .await
        .unwrap();
        Fleet {
            pki,
            port,
            _router: router,
            cloud,
            operator,
            served,
            _queryable: task,
            _token: token,
        }
    }

    async fn edge(&self, cn: &str) -> Session {
        open(
            cn,
            client_config("edge-mtls.json5", &self.pki, self.port, cn),
        )
        .await
    }

    async fn close(self, others: Vec<Session>) {
        for s in others {
            timed("close", s.close()).await.unwrap();
        }
        timed("close operator", self.operator.close())
            .await
            .unwrap();
        timed("close cloud", self.cloud.close()).await.unwrap();
    }
}

/// Ok payloads of the replies to one query on `key`.
async fn ask(session: &Session, key: &str, timeout: Duration) -> Vec<String> {
    let replies = timed(
        "get",
        session.get(key).payload("where next?").timeout(timeout),
    )
    .await
    .unwrap();
    let mut out = Vec::new();
    while let Ok(Ok(reply)) = tokio::time::timeout(STEP, replies.recv_async()).await {
        if let Ok(sample) = reply.result() {
            out.push(sample.payload().try_to_string().unwrap().into_owned());
        }
    }
    out
}

type Samples =
    zenoh::pubsub::Subscriber<zenoh::handlers::FifoChannelHandler<zenoh::sample::Sample>>;

async fn subscribe(session: &Session, key: &str) -> Samples {
    timed("declare subscriber", session.declare_subscriber(key))
        .await
        .unwrap()
}

fn text(sample: &zenoh::sample::Sample) -> String {
    sample.payload().try_to_string().unwrap().into_owned()
}

/// Puts `payload` on `key` from `session` every 100 ms until `sub` receives it; the
/// samples received on the way (in order, the last one being `payload`).
async fn put_until_received(
    session: &Session,
    key: &str,
    payload: &str,
    sub: &Samples,
) -> Vec<String> {
    let publisher = timed("declare publisher", session.declare_publisher(key))
        .await
        .unwrap();
    let deadline = tokio::time::Instant::now() + STEP;
    let mut seen = Vec::new();
    loop {
        assert!(
            tokio::time::Instant::now() < deadline,
            "{payload:?} on {key} never arrived (got {seen:?})"
        );
        timed("put", publisher.put(payload)).await.unwrap();
        while let Ok(Ok(sample)) =
            tokio::time::timeout(Duration::from_millis(100), sub.recv_async()).await
        {
            seen.push(text(&sample));
            if seen.last().map(String::as_str) == Some(payload) {
                return seen;
            }
        }
    }
}

/// Puts `payload` on `key` from `session` a few times, for messages that must be dropped.
async fn put_denied(session: &Session, key: &str, payload: &str) {
    let publisher = timed("declare publisher", session.declare_publisher(key))
        .await
        .unwrap();
    for _ in 0..5 {
        timed("put", publisher.put(payload)).await.unwrap();
        tokio::time::sleep(Duration::from_millis(50)).await;
    }
}

/// Everything `sub` receives within [`QUIET`].
async fn drain(sub: &Samples) -> Vec<String> {
    let mut seen = Vec::new();
    while let Ok(Ok(sample)) = tokio::time::timeout(QUIET, sub.recv_async()).await {
        seen.push(text(&sample));
    }
    seen
}

#[tokio::test(flavor = "multi_thread", worker_threads = 4)]
async fn the_right_certificates_query_the_planner_and_publish_their_own_robot() {
    let fleet = Fleet::start().await;
    let robot1 = fleet.edge("robot1").await;

    // Liveliness: robot1 sees the planner replica's token (replica selection works).
    assert!(
        net::wait_for_token(&robot1, &keys::planner_alive("cloud1").unwrap(), STEP)
            .await
            .unwrap(),
        "robot1 sees sfco/alive/planner/cloud1"
    );
    // Query: robot1 gets the planner's reply.
    let replies = ask(&robot1, &keys::planner("cloud1").unwrap(), STEP).await;
    assert_eq!(replies, vec!["plan for where next?".to_owned()]);
    assert_eq!(fleet.served.load(Ordering::SeqCst), 1);

    // Put: robot1's action reaches a subscriber on another client (the operator).
    let actions = subscribe(&fleet.operator, &keys::action("robot1").unwrap()).await;
    put_until_received(
        &robot1,
        &keys::action("robot1").unwrap(),
        "forward",
        &actions,
    )
    .await;
    let telemetry = subscribe(&fleet.operator, &keys::telemetry("robot1").unwrap()).await;
    put_until_received(
        &robot1,
        &keys::telemetry("robot1").unwrap(),
        "t=1",
        &telemetry,
    )
    .await;

    // Liveliness: robot1's own token is visible to the operator.
    let _alive = timed(
        "edge token",
        robot1
            .liveliness()
            .declare_token(keys::edge_alive("robot1").unwrap()),
    )
    .await
    .unwrap();
    assert!(
        net::wait_for_token(&fleet.operator, &keys::edge_alive("robot1").unwrap(), STEP)
            .await
            .unwrap(),
        "the operator sees sfco/alive/edge/robot1"
    );

    // Inputs: the operator's task for robot1 reaches robot1.
    let tasks = subscribe(&robot1, &keys::task("robot1").unwrap()).await;
    put_until_received(
        &fleet.operator,
        &keys::task("robot1").unwrap(),
        "go",
        &tasks,
    )
    .await;

    fleet.close(vec![robot1]).await;
}

#[tokio::test(flavor = "multi_thread", worker_threads = 4)]
async fn a_certificate_of_another_ca_or_none_cannot_connect() {
    let fleet = Fleet::start().await;

    // mallory: a well-formed client certificate, signed by another CA.
    let cfg = client_config("edge-mtls.json5", &fleet.pki, fleet.port, "mallory");
    let opened = timed("mallory open", zenoh::open(cfg)).await;
    assert!(opened.is_err(), "a certificate of another CA is refused");

    // No client certificate at all (mTLS off on the client side).
    let mut cfg = client_config("edge-mtls.json5", &fleet.pki, fleet.port, "robot1");
    set(&mut cfg, "transport/link/tls/enable_mtls", "false");
    let opened = timed("anonymous open", zenoh::open(cfg)).await;
    assert!(opened.is_err(), "a client without a certificate is refused");

    // Plain TCP to the TLS port is refused too.
    let mut cfg = Config::default();
    set(&mut cfg, "mode", r#""client""#);
    set(
        &mut cfg,
        "connect/endpoints",
        &format!(r#"["tcp/127.0.0.1:{}"]"#, fleet.port),
    );
    set(&mut cfg, "scouting/multicast/enabled", "false");
    let opened = timed("tcp open", zenoh::open(cfg)).await;
    assert!(opened.is_err(), "plain TCP to the TLS listener is refused");

    assert_eq!(fleet.served.load(Ordering::SeqCst), 0);
    fleet.close(vec![]).await;
}

#[tokio::test(flavor = "multi_thread", worker_threads = 4)]
async fn no_other_certificate_can_publish_robot1s_action() {
    let fleet = Fleet::start().await;
    let robot1 = fleet.edge("robot1").await;
    let robot2 = fleet.edge("robot2").await;
    let guest = fleet.edge("guest").await;
    let action1 = keys::action("robot1").unwrap();
    let actions = subscribe(&fleet.operator, &action1).await;
    // The path works: robot1's action arrives.
    put_until_received(&robot1, &action1, "warm-up", &actions).await;

    // robot2 (fleet CA, CN robot2), guest (fleet CA, unlisted CN) and the planner
    // replica cannot publish robot1's action: the operator only ever sees robot1's.
    put_denied(&robot2, &action1, "forged by robot2").await;
    put_denied(&guest, &action1, "forged by guest").await;
    put_denied(&fleet.cloud, &action1, "forged by cloud1").await;
    let seen = put_until_received(&robot1, &action1, "sentinel", &actions).await;
    let mut seen = seen
        .into_iter()
        .chain(drain(&actions).await)
        .collect::<Vec<_>>();
    seen.retain(|s| s != "sentinel" && s != "warm-up");
    assert!(seen.is_empty(), "forged actions arrived: {seen:?}");

    // robot2 may publish its own action.
    let action2 = keys::action("robot2").unwrap();
    let actions2 = subscribe(&fleet.operator, &action2).await;
    put_until_received(&robot2, &action2, "robot2 forward", &actions2).await;

    fleet.close(vec![robot1, robot2, guest]).await;
}

#[tokio::test(flavor = "multi_thread", worker_threads = 4)]
async fn a_robot_cannot_read_or_write_another_robots_inputs() {
    let fleet = Fleet::start().await;
    let robot1 = fleet.edge("robot1").await;
    let robot2 = fleet.edge("robot2").await;

    // robot2 cannot read robot1's task although robot1 receives it.
    let task1 = keys::task("robot1").unwrap();
    let tasks_at_robot1 = subscribe(&robot1, &task1).await;
    let tasks_at_robot2 = subscribe(&robot2, &task1).await;
    put_until_received(&fleet.operator, &task1, "robot1, go", &tasks_at_robot1).await;
    let leaked = drain(&tasks_at_robot2).await;
    assert!(
        leaked.is_empty(),
        "robot2 received robot1's task: {leaked:?}"
    );

    // robot2 cannot send robot1 a task (only operators do).
    put_denied(&robot2, &task1, "forged task").await;
    let seen = put_until_received(&fleet.operator, &task1, "sentinel", &tasks_at_robot1).await;
    let seen = seen
        .into_iter()
        .chain(drain(&tasks_at_robot1).await)
        .collect::<Vec<_>>();
    assert!(
        !seen.iter().any(|s| s == "forged task"),
        "robot2 sent robot1 a task: {seen:?}"
    );

    fleet.close(vec![robot1, robot2]).await;
}

#[tokio::test(flavor = "multi_thread", worker_threads = 4)]
async fn an_unlisted_name_cannot_query_the_planner_but_a_listed_robot_can() {
    let fleet = Fleet::start().await;
    let robot2 = fleet.edge("robot2").await;
    let guest = fleet.edge("guest").await;

    // robot2 (a listed robot) gets a plan.
    assert!(
        net::wait_for_token(&robot2, &keys::planner_alive("cloud1").unwrap(), STEP)
            .await
            .unwrap(),
        "robot2 sees sfco/alive/planner/cloud1"
    );
    assert_eq!(
        ask(&robot2, &keys::planner("cloud1").unwrap(), STEP).await,
        vec!["plan for where next?".to_owned()]
    );
    let served = fleet.served.load(Ordering::SeqCst);
    assert_eq!(served, 1);

    // The guest (fleet CA, unlisted CN) gets nothing, its query never reaches the
    // queryable, and it cannot see the replica's liveliness token.
    let replies = ask(
        &guest,
        &keys::planner("cloud1").unwrap(),
        Duration::from_secs(1),
    )
    .await;
    assert!(replies.is_empty(), "the guest got a plan: {replies:?}");
    assert_eq!(fleet.served.load(Ordering::SeqCst), served);
    assert!(
        !net::wait_for_token(&guest, &keys::planner_alive("cloud1").unwrap(), QUIET)
            .await
            .unwrap(),
        "the guest sees the planner's liveliness token"
    );

    fleet.close(vec![robot2, guest]).await;
}

#[tokio::test(flavor = "multi_thread", worker_threads = 4)]
async fn an_edge_cannot_pose_as_a_planner_replica() {
    let fleet = Fleet::start().await;
    let robot1 = fleet.edge("robot1").await;
    let robot2 = fleet.edge("robot2").await;
    assert!(
        net::wait_for_token(&robot1, &keys::planner_alive("cloud1").unwrap(), STEP)
            .await
            .unwrap(),
        "robot1 sees sfco/alive/planner/cloud1"
    );

    // robot2's queryable and token on sfco/planner/fake are invisible to robot1.
    let fake = timed(
        "fake queryable",
        robot2.declare_queryable(keys::planner("fake").unwrap()),
    )
    .await
    .unwrap();
    let fake_token = timed(
        "fake token",
        robot2
            .liveliness()
            .declare_token(keys::planner_alive("fake").unwrap()),
    )
    .await
    .unwrap();
    assert!(
        !net::wait_for_token(&robot1, &keys::planner_alive("fake").unwrap(), QUIET)
            .await
            .unwrap(),
        "robot1 sees a planner token declared by robot2"
    );
    let replies = ask(
        &robot1,
        &keys::planner("fake").unwrap(),
        Duration::from_secs(1),
    )
    .await;
    assert!(
        replies.is_empty(),
        "robot2's fake planner replied: {replies:?}"
    );
    assert!(
        fake.try_recv().unwrap().is_none(),
        "robot2's queryable received robot1's query"
    );
    drop(fake_token);
    drop(fake);

    fleet.close(vec![robot1, robot2]).await;
}

/// Answers every query on `key` from `session` with `text`.
async fn serve_text(
    session: &Session,
    key: &str,
    text: &'static str,
) -> tokio::task::JoinHandle<()> {
    let q = timed("declare queryable", session.declare_queryable(key))
        .await
        .unwrap();
    tokio::spawn(async move {
        while let Ok(query) = q.recv_async().await {
            let _ = query.reply(query.key_expr().clone(), text).await;
        }
    })
}

/// `sfco-cloud status` as the operator: it reads the stats of a replica and of a robot;
/// another robot reads neither.
#[tokio::test(flavor = "multi_thread", worker_threads = 4)]
async fn the_operator_reads_the_stats_queryables_and_a_robot_does_not() {
    let fleet = Fleet::start().await;
    let robot1 = fleet.edge("robot1").await;
    let robot2 = fleet.edge("robot2").await;
    let planner_stats = keys::planner_stats("cloud1").unwrap();
    let robot_stats = keys::robot_stats("robot1").unwrap();
    let a = serve_text(&fleet.cloud, &planner_stats, "cloud1 stats").await;
    let b = serve_text(&robot1, &robot_stats, "robot1 stats").await;
    // The operator gets both (retried while the declarations propagate).
    for (key, want) in [
        (&planner_stats, "cloud1 stats"),
        (&robot_stats, "robot1 stats"),
    ] {
        let deadline = tokio::time::Instant::now() + STEP;
        loop {
            let got = ask(&fleet.operator, key, Duration::from_secs(1)).await;
            if got == vec![want.to_owned()] {
                break;
            }
            assert!(
                tokio::time::Instant::now() < deadline,
                "the operator never got {key}: {got:?}"
            );
        }
    }
    // robot2 gets neither.
    for key in [&planner_stats, &robot_stats] {
        let got = ask(&robot2, key, Duration::from_secs(1)).await;
        assert!(got.is_empty(), "robot2 read {key}: {got:?}");
    }
    a.abort();
    b.abort();
    fleet.close(vec![robot1, robot2]).await;
}

#[test]
fn the_plain_and_the_mtls_router_share_their_rules_and_policies() {
    let plain = Config::from_file(shipped("router.json5")).expect("router.json5");
    let mtls = Config::from_file(shipped("router-mtls.json5")).expect("router-mtls.json5");
    for key in [
        "mode",
        "access_control/enabled",
        "access_control/default_permission",
        "access_control/rules",
        "access_control/policies",
    ] {
        assert_eq!(
            plain.get_json(key).unwrap(),
            mtls.get_json(key).unwrap(),
            "{key} differs between router.json5 and router-mtls.json5"
        );
    }
    assert_eq!(mtls.get_json("mode").unwrap(), r#""router""#);
    assert_eq!(
        mtls.get_json("access_control/default_permission").unwrap(),
        r#""deny""#
    );
}

/// The plain router (`router.json5` over TCP) on a free port, its access control
/// `enabled` or not; with `users`, its usrpwd dictionary, else no login configured.
fn plain_router(acl: bool, users: Option<&Path>) -> (zenohd::Zenohd, u16) {
    let port = net::free_port().unwrap();
    let auth = match users {
        Some(f) => format!(
            "transport/auth/usrpwd/dictionary_file:{}",
            json(&f.display().to_string())
        ),
        None => "transport/auth/usrpwd:{}".to_owned(),
    };
    let router = zenohd::Zenohd::start(
        Some(&shipped("router.json5")),
        &format!("tcp/127.0.0.1:{port}"),
        port,
        &[auth, format!("access_control/enabled:{acl}")],
    );
    (router, port)
}

fn anonymous_client(port: u16) -> Config {
    let mut cfg = Config::default();
    set(&mut cfg, "mode", r#""client""#);
    set(
        &mut cfg,
        "connect/endpoints",
        &format!(r#"["tcp/127.0.0.1:{port}"]"#),
    );
    set(&mut cfg, "scouting/multicast/enabled", "false");
    cfg
}

/// What two anonymous clients of the plain router without a login dictionary get
/// through, its access control `enabled` or not: (robot1's action arrived at the other
/// client, the other client's planner replied).
async fn anonymous_exchange(acl: bool) -> (bool, bool) {
    let (_router, port) = plain_router(acl, None);
    let client = || anonymous_client(port);
    let cloud = open("anonymous cloud", client()).await;
    let edge = open("anonymous edge", client()).await;
    // Both are connected to the same router.
    let a: Vec<_> = timed("routers", cloud.info().routers_zid()).await.collect();
    let b: Vec<_> = timed("routers", edge.info().routers_zid()).await.collect();
    assert_eq!(a.len(), 1, "the cloud is connected to one router");
    assert_eq!(a, b, "both are connected to the same router");

    let action = keys::action("robot1").unwrap();
    let actions = subscribe(&cloud, &action).await;
    let queryable = timed(
        "anonymous queryable",
        cloud.declare_queryable(keys::planner("cloud1").unwrap()),
    )
    .await
    .unwrap();
    let answer = tokio::spawn(async move {
        while let Ok(q) = queryable.recv_async().await {
            let _ = q.reply(q.key_expr().clone(), "a plan").await;
        }
    });
    // Let the declarations reach the edge (when they are allowed to).
    tokio::time::sleep(QUIET).await;
    put_denied(&edge, &action, "anonymous action").await;
    let delivered = !drain(&actions).await.is_empty();
    let replied = !ask(
        &edge,
        &keys::planner("cloud1").unwrap(),
        Duration::from_secs(1),
    )
    .await
    .is_empty();
    answer.abort();
    for s in [edge, cloud] {
        timed("close", s.close()).await.unwrap();
    }
    (delivered, replied)
}

/// The plain router (`router.json5`) over TCP: zenohd refuses a client that does not
/// log in; without the login dictionary such a client connects but may do nothing, while
/// the same two clients with the access control off do get through (so it is the rules
/// that stop them). (Logging in as a listed user needs zenoh's `auth_usrpwd` feature,
/// which the workspace does not enable; zenohd has it.)
#[tokio::test(flavor = "multi_thread", worker_threads = 4)]
async fn the_plain_router_refuses_or_stops_an_anonymous_client() {
    let dir = TempDir::new("plain");
    let users = dir.0.join("users.txt");
    std::fs::write(&users, "robot1:secret1\ncloud1:secret2\n").unwrap();
    let (router, port) = plain_router(true, Some(&users));
    let opened = timed("anonymous open", zenoh::open(anonymous_client(port))).await;
    assert!(opened.is_err(), "zenohd lets a client in without a login");
    drop(router);

    assert_eq!(
        anonymous_exchange(false).await,
        (true, true),
        "without access control the action arrives and the planner replies"
    );
    assert_eq!(
        anonymous_exchange(true).await,
        (false, false),
        "with the shipped rules an anonymous action arrives nowhere and an anonymous planner is unreachable"
    );
}
