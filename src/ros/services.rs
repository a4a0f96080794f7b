//! The node's services: one generic request loop, and the request-reply
//! exchange with the tick loop (a oneshot answer with a timeout).

use std::future::Future;
use std::time::Duration;

use futures::StreamExt;
use ros2_client::{Message, Server};

use super::msgs::Padded;
use super::ticker::{Control, Reply};

/// How long a service waits for the tick loop's answer.
pub const ANSWER_TIMEOUT: Duration = Duration::from_secs(2);

/// Answers every request `server` receives with `handle`, until the
/// request stream ends; each response padded to a multiple of 4 bytes
/// where `pad` ([`Padded`]).
pub async fn serve<Req, Resp, F, Fut>(server: Server<Req, Padded<Resp>>, pad: bool, mut handle: F)
where
    Req: Message + Clone + 'static,
    Resp: Message + 'static,
    F: FnMut(Req) -> Fut,
    Fut: Future<Output = Resp>,
{
    let requests = server.receive_request_stream();
    futures::pin_mut!(requests);
    while let Some(r) = requests.next().await {
        let Ok((id, request)) = r else { continue };
        let response = Padded::new(handle(request).await, pad);
        if let Err(e) = server.async_send_response(id, response).await {
            log::warn!("cannot send a service response: {e:?}");
        }
    }
}

/// Sends the tick loop a request and waits for its answer.
///
/// # Errors
/// The loop's own refusal, or that it stopped or did not answer in time.
pub async fn ask(
    tx: &std::sync::mpsc::Sender<Control>,
    make: impl FnOnce(Reply) -> Control,
) -> Result<(), String> {
    let (reply, answer) = tokio::sync::oneshot::channel();
    tx.send(make(reply))
        .map_err(|_| "the tick loop has stopped".to_string())?;
    match tokio::time::timeout(ANSWER_TIMEOUT, answer).await {
        Err(_) => Err(format!(
            "the tick loop did not answer within {} s",
            ANSWER_TIMEOUT.as_secs()
        )),
        Ok(Err(_)) => Err("the tick loop has stopped".to_string()),
        Ok(Ok(r)) => r,
    }
}
